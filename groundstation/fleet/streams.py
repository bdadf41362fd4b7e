"""The telemetry a run asks its vehicles for: MAV_CMD_SET_MESSAGE_INTERVAL scaled to the run's speed.

Why: an autopilot schedules its streams on its own clock. A real one runs in real time; a simulated
one (ArduPilot SITL, PX4 SITL, our emulator) runs them on sim time, so at x20 each of its streams
comes twenty times as often per wall second: 50 emulated vehicles at their defaults (HEARTBEAT 1 Hz,
GLOBAL_POSITION_INT 5 Hz, SYS_STATUS, MISSION_CURRENT, ATTITUDE 1 Hz) sent the ground station about
9000 messages a wall second, which it parsed and recorded in Python while it uploaded 50 missions,
and the uploads starved. So on an accelerated run the ground station asks each vehicle for every
stream at the wall rate the vehicle would send it in real time - the ground station's load then does
not grow with the speed - but never slower, in the vehicle's own time, than the runtime needs:

- GLOBAL_POSITION_INT at least every NEED s of vehicle time: it carries the vehicle's clock
  (time_boot_ms: mission time), the arrival at a target's waypoint (a hold lasts several seconds),
  and the lost-link watch counts its datagrams (a vehicle is lost after 3 s of mission time);
- MISSION_CURRENT as often (its default, so it is not asked): it says which target is being flown;
- HEARTBEAT is left alone: every peer of the vehicle (the agents, another ground station) relies on
  its 1 Hz;
- SYS_STATUS and ATTITUDE: nothing in the run waits on them, so they keep their real-time wall rate.

Both autopilots honour the command per link: ArduPilot's GCS_MAVLINK::set_message_interval (interval
in whole milliseconds, at most 60 s), PX4's MavlinkReceiver (the stream's rate on that instance). At
speed 1 (real vehicles) nothing is asked: their stream configuration is the operator's.

    intervals(20.0)  -> {GLOBAL_POSITION_INT: 1_000_000, SYS_STATUS: 20_000_000, ATTITUDE: 20_000_000}
"""
from __future__ import annotations

from swarmlink.mavlink.items import mavlink as M

NEED = 1.0                 # vehicle s: the longest interval of the streams the runtime needs
MAX_INTERVAL = 60.0        # s: the longest ArduPilot honours (it clamps what is longer)

# message id -> (its default interval in s, as stock autopilots stream it, the longest the runtime allows)
STREAMS: dict[int, tuple[float, float]] = {
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: (0.2, NEED),
    M.MAVLINK_MSG_ID_MISSION_CURRENT: (1.0, NEED),
    M.MAVLINK_MSG_ID_SYS_STATUS: (1.0, MAX_INTERVAL),
    M.MAVLINK_MSG_ID_ATTITUDE: (1.0, MAX_INTERVAL),
}


def intervals(speed: float) -> dict[int, int]:
    """{message id: interval in microseconds of vehicle time} to ask for at `speed` ({} at real time)."""
    if not speed > 1.0:
        return {}
    out = {}
    for mid, (default, longest) in STREAMS.items():
        sec = min(default * speed, longest, MAX_INTERVAL)
        if sec > default:
            out[mid] = int(round(sec * 1e6))
    return out
