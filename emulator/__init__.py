"""Many lightweight emulated MAVLink autopilots in one process (no SITL needed).

Public API: Emulator (run it: sockets + loop thread), Emulation (the sans-IO core), the config
values (EmulatorConfig, VehicleSpec, Box, Disturbance, Impairment, Rates, grid) and the clocks.
"""
from .clock import LockstepClock, RealClock
from .config import Box, ConfigError, Disturbance, EmulatorConfig, Impairment, Rates, VehicleSpec, grid
from .core import Emulation
from .runner import Emulator

__all__ = ["Box", "ConfigError", "Disturbance", "Emulation", "Emulator", "EmulatorConfig", "Impairment",
           "LockstepClock", "Rates", "RealClock", "VehicleSpec", "grid"]
