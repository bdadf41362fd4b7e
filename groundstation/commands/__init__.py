"""One module per `swarm` subcommand: each registers its parser and runs library code."""
