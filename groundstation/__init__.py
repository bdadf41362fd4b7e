"""Ground station: scenario -> plan -> MAVLink missions -> command and monitor the swarm."""
