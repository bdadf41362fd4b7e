"""RunOptions: everything one `swarm run` is configured with, as one value; FleetOptions: the runtime's part.

Why a value and not keyword arguments: the CLI, the tests and the benchmarks build runs; a frozen
dataclass with defaults is one place that names every knob (and its default), can be printed,
compared and `dataclasses.replace`d, and keeps `fly()`'s signature to the scenario, the options and
the caller's hooks.

Why two: groundstation.fleet.Fleet flies any vehicles it is given addresses for, real ones too,
and needs only how to fly them (FleetOptions: speed, collaboration, lost-link and connect timeouts,
horizon, status period, take-off, transfer window); planning, recording, the bus and the embedded
emulator and agents are fly()'s business (RunOptions). `RunOptions.fleet_options()` is the one
place the runtime's knobs are taken from a run's; the runtime-only ones keep their defaults.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any


class Execution(StrEnum):
    """Where the embedded emulator and agents run (RunOptions.emulator, RunOptions.agent_mode)."""
    AUTO = "auto"            # by fleet size (groundstation.fleet.embedded: PROCESS_ABOVE, POOL_ABOVE)
    PROCESS = "process"      # a child process
    THREAD = "thread"        # in this process


EXECUTION_MODES = tuple(m.value for m in Execution)


@dataclass(frozen=True)
class FleetOptions:
    """The fleet runtime's own knobs: what groundstation.fleet.Fleet needs to fly any vehicles."""
    speed: float = 1.0                 # sim seconds per wall second (emulator speed; 1 for real vehicles)
    collab: bool = True
    lost_after: float = 3.0            # mission seconds without a heartbeat before a vehicle is lost
    connect_timeout: float = 15.0      # wall seconds to hear every vehicle
    horizon: float | None = None       # mission seconds after which the run stops (default from deadlines)
    status_period: float = 0.25        # wall seconds between status publications / view refreshes
    takeoff: bool = True               # GUIDED take-off before AUTO (False: AUTO from the ground)
    window: int = 64                   # mission transfers in flight at once


@dataclass(frozen=True)
class RunOptions:
    # the mission
    speed: float = 1.0                      # sim seconds per wall second (emulator; 1 for real vehicles)
    collab: bool = True                     # the agents may ask each other for help
    horizon: float | None = None            # mission s after which the run stops (default: from the deadlines)
    # planning
    seed: int = 0
    objective: str = "deadline"                # every deadline first, then the paper's cost
    plan_time: float | None = None          # wall s for the planner (None: iteration-bounded)
    plan_iterations: int | None = None
    # recording
    record: str | None = None               # MCAP path (default logs/<mission>-<time>.mcap)
    live_file: bool = True                  # write the live-run file for `swarm status` and friends
    foxglove: bool = False                  # serve the recording's channels live to Foxglove (WebSocket)
    foxglove_host: str = "127.0.0.1"        # loopback unless asked, like the bus
    foxglove_port: int = 8765               # Foxglove's default; 0 = any free port
    foxglove_traffic: float = 1.0           # Hz per traffic channel to viewers (0 = all; swarmlink.record.live)
    # real vehicles and the bus
    connect: dict[int, str] | None = None   # {sysid: MAVLink address}: fly these instead of the emulator
    connect_timeout: float = 15.0           # wall s to hear every vehicle
    zenoh_connect: str | None = None        # join this router (with connect) instead of hosting a hub
    zenoh_listen: str | None = None         # host the bus on this endpoint
    zenoh_secure: str | None = None         # a `swarm router --secure DIR` bus, as identity "gcs"
    signing_key: bytes | None = None        # MAVLink 2 signing
    resume: bool = False                    # pick up the swarm of a `--connect` run whose ground station died
    # the embedded emulator and agents
    agents: bool = True
    agent_config: Any = None                # swarmlink.collab Config for the embedded agents
    emulator: str = "auto"                  # auto | process | thread
    agent_mode: str = "auto"                # auto | process | thread

    def __post_init__(self) -> None:
        for name in ("emulator", "agent_mode"):
            if getattr(self, name) not in EXECUTION_MODES:
                raise ValueError(f"{name} must be one of {', '.join(EXECUTION_MODES)}, not {getattr(self, name)!r}")

    def fleet_options(self) -> FleetOptions:
        """The runtime's knobs of this run."""
        return FleetOptions(speed=self.speed, collab=self.collab, horizon=self.horizon,
                            connect_timeout=self.connect_timeout)
