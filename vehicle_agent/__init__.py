"""Per-UAV agent: MAVLink to its autopilot, Zenoh to its peers, the collaboration FSM."""
