"""Shared wire package: MAVLink protocol cores, the Zenoh bus, MCAP recording."""
