"""One `swarm run`, as a library call the CLI and the tests share:

    result = fly(scenario, RunOptions(speed=20, collab=True, record="logs/x.mcap"))   # the `swarm run --json` object

It plans, opens the recorder, starts the embedded emulator + agents + Zenoh hub (or connects to real
vehicles given as {sysid: address}, hosting or joining a bus), runs the fleet runtime, and always
stops what it started. `on_fleet(fleet)` is called once the runtime exists (tests use it to act
during the run), `on_status(fleet)` every status period (the live view), `on_phase(text)` for each
step a human may want to follow. `info` receives the live endpoint, the plan and the runtime.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from groundstation import liverun
from groundstation.fleet.errors import FleetError
from groundstation.fleet.options import RunOptions
from groundstation.fleet.runstate import ResumeError, prior_plan, resumed, same_plan, state_writer
from groundstation.fleet.runtime import Fleet
from groundstation.scenario import Scenario, dumps

log = logging.getLogger("groundstation.fleet")


def default_record_path(scenario: Scenario, logs: str | Path = "logs") -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return str(Path(logs) / f"{scenario.mission.name}-{stamp}.mcap")


@dataclass
class RunInfo:
    """What the caller may want besides the JSON (the live endpoint, the plan, the runtime)."""
    endpoint: str = ""
    foxglove: str = ""                      # the live view's ws:// URL (RunOptions.foxglove)
    plan: Any = None
    fleet: Fleet | None = None
    agent_errors: int = 0
    result: dict | None = None      # the JSON of a run that started and then failed or was interrupted


def fly(scenario: Scenario, options: RunOptions = RunOptions(), *,
        on_fleet: Callable[[Fleet], None] | None = None, on_status: Callable[[Fleet], None] | None = None,
        on_phase: Callable[[str], None] | None = None, info: RunInfo | None = None) -> dict:
    """ResumeError (a ValueError) before anything starts when `options.resume` finds nothing to resume."""
    o = options
    info = info if info is not None else RunInfo()
    say = on_phase or log.info
    prior = None
    if o.resume:                            # the run to pick up, and the settings it was flown with
        o, prior = resumed(scenario, o)
        say(f"resuming the run of pid {prior.doc.get('pid')} (its recording {prior.mcap or 'unknown'})")
    emb = _embedded(scenario, o) if o.connect is None else None   # its child processes start while we plan
    rec = bus = fleet = live = viewer = writer = None
    finished = False
    try:
        if o.foxglove:                      # before planning (a taken port fails at once) and before the
            viewer = _foxglove(o)           # recorder's first records (the plan drawn is latched)
            info.foxglove = viewer.url
            say(f"Foxglove live view on {viewer.url} (Foxglove: Open connection -> Foxglove WebSocket)")
        say(f"planning {len(scenario.targets)} targets for {len(scenario.uavs)} UAVs")
        # a resumed run scores the dead run's routes again instead of annealing (the swarm is unattended)
        info.plan = plan = (prior_plan(scenario, prior) if prior is not None else None) or _plan(scenario, o)
        say(f"plan: objective {plan.objective}" + (f", {plan.phase.replace('_', ' ')}" if plan.phase else "")
            + (f", late targets {list(plan.late_targets)}" if plan.late_targets else ", every deadline met"))
        if prior is not None:
            same_plan(plan, prior)
        rec, extra = _recorder(scenario, plan, o, viewer, prior)
        if emb is not None:
            say(f"starting the emulator ({len(scenario.uavs)} vehicles, speed x{o.speed:g}), "
                f"{'agents, ' if o.agents else ''}Zenoh hub")
            emb.set_recorder(rec)
            emb.start()
            addresses, bus, info.endpoint = emb.addresses, emb.bus, emb.endpoint
        else:
            addresses = o.connect
            bus, info.endpoint = _bus(o)
            from swarmlink.bus import keys as bus_keys
            rec.attach(bus, bus_keys.mission_all(scenario.mission.name))
        if o.live_file:
            live = liverun.register(scenario.mission.name, info.endpoint, rec.path)   # one file per run
        info.fleet = fleet = Fleet(scenario, plan, addresses, bus=bus, recorder=rec, options=o.fleet_options(),
                                   on_status=on_status, on_lost=emb.stop_agent if emb is not None else None,
                                   signing_key=o.signing_key, run_extra=extra, prior=prior)
        if emb is None:                     # vehicles that outlive this process: a run-state to resume from
            fleet.state_writer = writer = state_writer(scenario, plan, o, fleet, rec, info.endpoint, prior)
        if on_fleet is not None:
            on_fleet(fleet)
        say(f"connecting to {len(addresses)} vehicles; the live run is on Zenoh {info.endpoint}")
        try:
            result = fleet.run()
        except (FleetError, KeyboardInterrupt):
            info.result = _so_far(fleet)        # the run started: its JSON so far, for the caller to print
            raise
        finished = True
        if emb is not None:
            info.agent_errors = emb.agent_errors()
        return result
    finally:
        if writer is not None:
            if finished:
                writer.remove()             # nothing left to resume
            elif writer.writes:
                log.warning("the missions fly on: `swarm run %s --resume` picks the run up (%s)",
                            scenario.source or scenario.mission.name, writer.path)
        if live is not None:
            liverun.unregister(live)
        if fleet is not None:
            fleet.close()
        if emb is not None:
            emb.stop()                      # the agents' last frames reach the recorder before it closes
        elif bus is not None:
            bus.close()
        if rec is not None:
            rec.close()
        if viewer is not None:              # after the recorder: the last records reach the viewer too
            viewer.close()
            log.info("Foxglove live view: %d messages sent, %d held back by the limits, %d dropped (the pump "
                     "was behind)", viewer.sent, viewer.limited, viewer.dropped)


def _foxglove(o: RunOptions):
    """The live Foxglove server, to be the recorder's sink (a slow viewer never slows the run: its
    messages are dropped and counted, swarmlink.record.live)."""
    from swarmlink.record.live import Limits, LiveServer
    try:
        return LiveServer(o.foxglove_host, o.foxglove_port, limits=Limits(traffic_hz=o.foxglove_traffic))
    except Exception as e:                  # the SDK's error for a taken port or a bad host
        raise FleetError(f"cannot serve Foxglove on {o.foxglove_host}:{o.foxglove_port}: {e}") from None


def world_of(scenario: Scenario):
    """The recording's picture of the scenario (origin, starts, targets, obstacles), built from the
    Scenario at hand rather than parsed again from its TOML."""
    from swarmlink.record.view import World
    o = scenario.mission.origin
    return World((o.lat, o.lon, o.alt), {u.id: tuple(u.start) for u in scenario.uavs},
                 {t.id: (tuple(t.position), t.deadline) for t in scenario.targets},
                 [(tuple(b.min), tuple(b.max)) for b in scenario.obstacles])


def _so_far(fleet: Fleet) -> dict | None:
    try:
        return fleet.outcome.result()
    except Exception:                           # noqa: BLE001  the failure being reported matters more
        log.debug("no result of the failed run", exc_info=True)
        return None


def _embedded(scenario: Scenario, o: RunOptions):
    """The emulator, the agents and the hub for this run, their child processes started now."""
    from groundstation.fleet.embedded import Embedded
    return Embedded(scenario, speed=o.speed, collab=o.collab, agents=o.agents, zenoh_listen=o.zenoh_listen,
                    signing_key=o.signing_key, agent_config=o.agent_config, emulator=o.emulator,
                    agent_mode=o.agent_mode).prestart()


def _plan(scenario: Scenario, o: RunOptions):
    from groundstation.planner import plan
    return plan(scenario, objective=o.objective, solver="sa", seed=o.seed, time_limit=o.plan_time,
                max_iter=o.plan_iterations)


def _recorder(scenario: Scenario, plan, o: RunOptions, sink=None, prior=None):
    """The run's recorder (with `sink`, the live view, from its first record) with its metadata written,
    and the metadata extras (the runtime re-writes them). A resumed run's names the recording it
    continues (`resumes`)."""
    from swarmlink.record.recorder import Recorder
    rec = Recorder(o.record or default_record_path(scenario))
    if sink is not None:
        rec.add_sink(sink)
    extra = {"speed": o.speed, "collab": o.collab, "source": scenario.source}
    if prior is not None:
        extra["resumes"] = prior.mcap
    try:
        rec.write_run_info(scenario=scenario.mission.name, vehicles=len(scenario.uavs),
                           targets=len(scenario.targets), seed=o.seed, scenario_toml=dumps(scenario),
                           plan=plan.to_dict(), extra=extra, world=world_of(scenario))
    except BaseException:
        rec.close()
        raise
    return rec, extra


def _bus(o: RunOptions):
    """(Bus, endpoint) for real vehicles: a `swarm router --secure` bus as identity "gcs", a router to
    join, or a hub of our own (on `zenoh_listen`, else a free loopback port)."""
    from swarmlink.bus import Bus
    from swarmlink.bus.config import BusConfig, open_hub, open_session
    if o.zenoh_connect and o.zenoh_secure:
        from swarmlink.bus.secure import open_client
        return Bus(open_client(o.zenoh_secure, "gcs", o.zenoh_connect), name="gcs"), o.zenoh_connect
    if o.zenoh_connect:
        return Bus.open(BusConfig.client(o.zenoh_connect), name="gcs"), o.zenoh_connect
    if o.zenoh_listen:
        cfg = BusConfig.router(o.zenoh_listen)
        return Bus(open_session(cfg), name="gcs"), cfg.endpoint
    session, cfg = open_hub()
    return Bus(session, name="gcs"), cfg.endpoint


__all__ = ["fly", "RunInfo", "RunOptions", "FleetError", "ResumeError", "default_record_path"]
