"""Telemetry bridge: every MAVLink frame the ground station hears from a vehicle, republished on the
bus as `mavlink/<sysid>/<compid>/<MSGNAME>` (the convention of other MAVLink-over-Zenoh bridges), so
any Zenoh subscriber - a dashboard, `swarm replay --republish`'s consumers - sees the live swarm.

Frames go out unsigned (signatures and SETUP_SIGNING are stripped, as for the recorder: a signature
is for the link it was made on) and droppable: telemetry must never stall the runtime's loop when a
subscriber is slow. The bus's own counters say how many went out.
"""
from __future__ import annotations

import logging

from swarmlink.record_mavlink import strip_signature

log = logging.getLogger(__name__)


class TelemetryBridge:
    """A VehicleLink listener: fn(link, msg) for every message received from a vehicle."""

    def __init__(self, bus):
        self.bus = bus
        self.bridged = 0
        self.failed = 0

    def __call__(self, link, msg) -> None:
        buf = msg.get_msgbuf()
        frame = strip_signature(buf) if buf else None
        if not frame:
            return
        try:
            self.bus.publish_mavlink(frame, droppable=True)
            self.bridged += 1
        except Exception as e:          # a bus hiccup must never take the fleet's link loop down
            self.failed += 1
            if self.failed == 1:
                log.warning("telemetry bridge: %s", e)
