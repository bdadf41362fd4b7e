"""An emulated vehicle's mission store: swarmlink's MissionServer kept to the autopilot's storage rules.

Why here and not in the MissionServer: the server is the shared sans-IO protocol core; what a store
keeps of an item is the autopilot's (swarmlink.mavlink.autopilots.*_storage). The server asks
`check` for every item (the personality's accept list, NaN rules, frames; its own built-in checks run
first), and after a mission is committed `committed` rewrites it to what the autopilot would hand
back on download - ArduPilot's centimetre altitudes, uint16 holds, frames 3 and 0, item 0 = home -
so a download from the emulator equals a download from the real vehicle.
"""
from __future__ import annotations

from swarmlink.geo import enu_to_geodetic
from swarmlink.mavlink.autopilots.ardupilot_storage import home_item
from swarmlink.mavlink.autopilots.storage import MissionStorage
from swarmlink.mavlink.items import MissionItem, mavlink as M


class MissionStore:
    def __init__(self, vehicle, storage: MissionStorage):
        self.v, self.storage = vehicle, storage
        self.count = 0                       # the count of the upload in progress (from its MISSION_COUNT)
        self.verbatim = not storage.rewrites

    def announce(self, msg) -> None:
        """Every MISSION_COUNT addressed to the vehicle, before the server sees it."""
        if getattr(msg, "mission_type", 0) == M.MAV_MISSION_TYPE_MISSION:
            self.count = int(msg.count)
            text = self.v.p.no_space_text
            if text and self.count > self.storage.capacity:
                self.v.say(text.format(n=self.storage.capacity), M.MAV_SEVERITY_WARNING)

    def check(self, item: MissionItem) -> int | None:
        if item.mission_type != M.MAV_MISSION_TYPE_MISSION:
            return None
        return self.storage.check(item, index=item.seq, count=self.count)

    def home(self) -> MissionItem:
        lat, lon, alt = enu_to_geodetic(*self.v.home, *self.v.world.origin)
        return home_item(lat, lon, alt)

    def received(self, complete: bool = True) -> None:
        """An upload completed (MissionItemProtocol_Waypoints::complete says so on ArduPilot), or one
        that wrote in place ended early (complete=False: what it wrote is kept, nothing is said)."""
        if complete and self.v.p.upload_done_text:
            self.v.say(self.v.p.upload_done_text)
        self.committed()

    def committed(self) -> None:
        """The mission was replaced or cleared: keep what the autopilot keeps of it."""
        if self.verbatim:
            return
        items = self.v.mission.items()
        if not items:
            return
        kept = self.storage.expected_download(items, self.home() if self.storage.home_item else None)
        current = self.v.mission.current
        self.v.mission.load(M.MAV_MISSION_TYPE_MISSION, kept)
        self.v.mission.set_current(current)

    def home_changed(self) -> None:
        """Item 0 of a home-keeping autopilot is its current home (read at every download)."""
        if not self.verbatim and self.storage.home_item and self.v.mission.items():
            self.committed()
