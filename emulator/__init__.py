"""Many lightweight emulated MAVLink autopilots in one process."""
