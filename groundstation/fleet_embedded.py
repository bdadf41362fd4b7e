"""`swarm run` on embedded defaults: the emulator, one agent per UAV and a Zenoh hub, all in this process.

This is the one ground-station module that starts the other two packages (design.md: "the CLI may
start all three"); groundstation.fleet itself only speaks MAVLink and the bus, so it flies real
vehicles (`--connect`) just the same.

    with Embedded(scenario, speed=20, collab=True) as emb:     # emulator + hub + agents started
        emb.addresses            # {uav: "udpout:127.0.0.1:PORT"}
        emb.bus, emb.endpoint    # the hub's Bus and where `swarm status` connects
        emb.stop_agent(uav)      # what the fleet calls when a vehicle is lost

The agents share the hub's Zenoh session (one Bus wrapper each): 250 sessions would cost seconds
to open and hundreds of threads; Zenoh delivers a session's own puts to its local subscribers.
Their inboxes go through vehicle_agent.pool.SharedInboxes (one subscriber per key expression, not
six per agent: Zenoh scans every local subscriber on every put, so 1500 of them made each put in
the process cost ~0.3 ms). Past POOL_ABOVE agents they are stepped by one thread
(vehicle_agent.pool.AgentPool, asleep on their sockets) instead of one busy thread each, which
would starve the two cores, and they read their missions only once the plan is published (while the
vehicles climb), not during the uploads; a few agents read theirs as soon as it is verified, so at
x20 their flight-model warm-up is over before the mission starts.
Every agent's MAVLink link is recorded too (link name "agent<uav>").

The emulator runs in a child process (emulator.process.EmulatorProcess: its own interpreter, so the
vehicles' telemetry and mission answers no longer wait for this process's GIL) past PROCESS_ABOVE
vehicles, or always with `emulator="process"`; `emulator="thread"` keeps it in this process
(emulator.Emulator, as tests that look at its ground truth want). Its frames are recorded by the
ground-station side of each link, as a real vehicle's would be.
"""
from __future__ import annotations

import logging
import threading
from typing import Any

from groundstation.fleet_link import open_connection
from groundstation.scenario import Scenario
from swarmlink.bus import Bus
from swarmlink.bus_config import BusConfig, open_hub, open_session
from swarmlink.mavlink.transport import Connection

log = logging.getLogger("groundstation.fleet")
POOL_ABOVE = 16
PROCESS_ABOVE = 16          # more vehicles than this: the emulator gets its own process ("auto")
EMULATOR_MODES = ("auto", "process", "thread")


class RecordedConnection(Connection):
    """A Connection that hands every frame to the recorder (for links the fleet does not own)."""

    def __init__(self, inner: Connection, recorder, name: str):
        self.__dict__.update(inner.__dict__)
        self._rec, self._name = recorder, name

    def send(self, msg) -> None:
        super().send(msg)
        self._rec.mavlink(self._name, "tx", msg)

    def _drain(self) -> list:
        out = super()._drain()
        for m in out:
            self._rec.mavlink(self._name, "rx", m)
        return out


def profile(scenario: Scenario, uid: int):
    from vehicle_agent.predict import UavProfile
    t, o = scenario.type_of(uid), scenario.mission.origin
    return UavProfile(uav=uid, cruise_speed=t.cruise_speed, max_accel=t.max_accel, detect=t.detect,
                      handle=t.handle, assess=t.assess, origin=(o.lat, o.lon, o.alt),
                      obstacles=tuple((tuple(b.min), tuple(b.max)) for b in scenario.obstacles),
                      handover_time=scenario.mission.handover_time, mission=scenario.mission.name)


class Embedded:
    def __init__(self, scenario: Scenario, *, speed: float = 1.0, collab: bool = True, agents: bool = True,
                 recorder=None, zenoh_listen: str | None = None, signing_key: bytes | None = None,
                 agent_config: Any = None, emulator_kw: dict | None = None, emulator: str = "auto"):
        if emulator not in EMULATOR_MODES:
            raise ValueError(f"emulator must be one of {', '.join(EMULATOR_MODES)}, not {emulator!r}")
        self.emulator_mode = emulator
        self.scenario, self.speed, self.collab, self.with_agents = scenario, speed, collab, agents
        self.recorder, self.zenoh_listen, self.signing_key = recorder, zenoh_listen, signing_key
        self.agent_config, self.emulator_kw = agent_config, emulator_kw or {}
        self.emulator = None
        self.bus: Bus | None = None
        self.endpoint = ""
        self.addresses: dict[int, str] = {}
        self.agents: dict[int, Any] = {}
        self.pool = None
        self.shared = None                    # SharedInboxes of the agents' buses
        self._retired: list = []              # pooled agents of lost vehicles: no longer stepped
        self._lock = threading.Lock()

    @property
    def in_process(self) -> bool:
        """Whether the emulator runs as a thread of this process (else as a child process)."""
        if self.emulator_mode == "auto":
            return len(self.scenario.uavs) <= PROCESS_ABOVE
        return self.emulator_mode == "thread"

    def start(self) -> "Embedded":
        from emulator import Emulator, RealClock
        from emulator.process import EmulatorProcess
        from groundstation.commands.emulate import scenario_config
        try:
            cfg = scenario_config(self.scenario, 0, signing_key=self.signing_key, **self.emulator_kw)
            if self.in_process:
                self.emulator = Emulator(cfg, clock=RealClock(self.speed)).start()
            else:
                self.emulator = EmulatorProcess(cfg, speed=self.speed).start()
            for u in self.scenario.uavs:
                host, port = self.emulator.address(u.id)
                self.addresses[u.id] = f"udpout:{host}:{port}"
            if self.zenoh_listen:
                cfg = BusConfig.router(self.zenoh_listen)
                session = open_session(cfg)
            else:
                session, cfg = open_hub()
            self.endpoint = cfg.endpoint
            self.bus = Bus(session, name="gcs")
            if self.recorder is not None:
                from swarmlink import bus_keys
                self.recorder.attach(self.bus, bus_keys.mission_all(self.scenario.mission.name))
            if self.with_agents:
                self._start_agents()
        except BaseException:
            self.stop()
            raise
        return self

    def _start_agents(self) -> None:
        from vehicle_agent.agent import VehicleAgent
        from vehicle_agent.collab_fsm import Config
        from vehicle_agent.pool import SharedInboxes
        pooled = len(self.scenario.uavs) > POOL_ABOVE
        self.shared = SharedInboxes(self.bus.session)
        for u in self.scenario.uavs:
            conn = open_connection(self.addresses[u.id], u.id, 191, self.signing_key)
            if self.recorder is not None:
                conn = RecordedConnection(conn, self.recorder, f"agent{u.id}")
            bus = self.shared.bus(f"agent-{u.id}")
            a = VehicleAgent(profile(self.scenario, u.id), conn, bus, collab=self.collab,
                             config=self.agent_config or Config(), wait_for_plan=pooled)
            self.agents[u.id] = a if pooled else a.start()
        if pooled:
            from vehicle_agent.pool import AgentPool
            self.pool = AgentPool(list(self.agents.values())).start()

    def stop_agent(self, uav: int) -> None:
        """The agent of a lost vehicle dies with it (it would otherwise keep claiming its targets)."""
        with self._lock:
            a = self.agents.pop(uav, None)
        if a is None:
            return
        log.info("stopping the agent of UAV %s", uav)
        if self.pool is not None:
            self.pool.remove(a)               # the pool thread skips it from now on
            self._retired.append(a)
            return
        a.stop(timeout=2.0)
        a.bus.close()

    def agent_errors(self) -> int:
        return sum(a.errors for a in list(self.agents.values()) + self._retired)

    def stop(self) -> None:
        if self.pool is not None:
            self.pool.stop()                  # stops every agent still in it
            for a in self._retired:
                a.stop(timeout=1.0)
            for a in list(self.agents.values()) + self._retired:
                a.bus.close()
            self.agents, self._retired = {}, []
        for uav in list(self.agents):
            self.stop_agent(uav)
        if self.shared is not None:
            self.shared.close()
            self.shared = None
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        if self.emulator is not None:
            self.emulator.stop()
            if self.emulator.error is not None:
                log.error("emulator loop failed: %s", self.emulator.error)
            self.emulator = None

    def __enter__(self) -> "Embedded":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
