"""Sans-IO MAVLink microservice cores (mission transfer, command, link health) and thin transports."""
