"""A minimal MAVLink vehicle around our sans-IO servers, for conformance tests and the transfer bench.

Not the emulator (issue 4): just enough for MAVSDK, MAVProxy and our own client to talk to our
MissionServer over a real socket - HEARTBEAT as an ArduPilot copter, AUTOPILOT_VERSION with the MISSION_INT
capability on MAV_CMD_REQUEST_MESSAGE, MISSION_CURRENT at 1 Hz, DO_SET_MISSION_CURRENT, arm/disarm.

    shell = VehicleShell().start(); shell.address  -> "udpout:127.0.0.1:PORT" for a client; shell.stop()
    python tests/conformance/vehicle_shell.py [PORT] [--item-timeout S] [--retries N]   # foreground (bench)
"""
from __future__ import annotations

import threading

from swarmlink.mavlink.autopilots import ArduCopter
from swarmlink.mavlink.command_server import CommandReply, CommandServer
from swarmlink.mavlink.items import mavlink as M
from swarmlink.mavlink.link import Link
from swarmlink.mavlink.mission_server import MissionServer
from swarmlink.mavlink.transport import Connection, Driver

CAPS = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)


class _Periodic:
    """MISSION_CURRENT at 1 Hz, as ArduPilot and PX4 send it."""

    def __init__(self, mission: MissionServer):
        self.mission, self.next = mission, 0.0

    def poll(self, now):
        if now < self.next:
            return []
        self.next = now + 1.0
        return [self.mission.mission_current_msg()]

    def handle(self, msg, now):
        return []


class VehicleShell:
    def __init__(self, port: int = 0, sysid: int = 1, compid: int = 1, *, capacity: int = 1000,
                 item_timeout: float = 0.25, retries: int = 5, armed: bool = False,
                 heartbeat_interval: float = 1.0, tcp: bool = False, signing_key: bytes | None = None,
                 **mission_kw):
        self.sysid, self.compid, self.armed = sysid, compid, armed
        self.conn = Connection(f"{'tcpin' if tcp else 'udpin'}:127.0.0.1:{port}", sysid, compid,
                               signing_key=signing_key)
        sock = self.conn.conn.listen if tcp else self.conn.conn.port
        self.port = sock.getsockname()[1]
        self.address = f"{'tcp' if tcp else 'udpout'}:127.0.0.1:{self.port}"
        self.link = Link(sysid, compid, mav_type=M.MAV_TYPE_QUADROTOR, autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                         heartbeat_interval=heartbeat_interval)
        self.link.set_status(system_status=M.MAV_STATE_STANDBY, base_mode=M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        mission_kw.setdefault("rules", ArduCopter().storage.upload_rules)    # it says it is an ArduPilot
        self.mission = MissionServer(sysid, compid, capacity, item_timeout=item_timeout, retries=retries,
                                     **mission_kw)
        self.commands = CommandServer(sysid, compid)
        self.commands.register(M.MAV_CMD_REQUEST_MESSAGE, self._request_message)
        self.commands.register(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                               lambda r, n: CommandReply(0, messages=(self.autopilot_version(),)))
        self.commands.register(M.MAV_CMD_DO_SET_MISSION_CURRENT, self.mission.set_current_command)
        self.commands.register(M.MAV_CMD_COMPONENT_ARM_DISARM, self._arm)
        self.driver = Driver(self.conn, [self.link, self.mission, self.commands, _Periodic(self.mission)])
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._set_armed(armed)

    def autopilot_version(self):
        return M.MAVLink_autopilot_version_message(CAPS, 0x04050000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                                   0x5357524D00000000 + self.sysid)

    def _request_message(self, req, now):
        if int(req.params[0]) == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return CommandReply(M.MAV_RESULT_ACCEPTED, messages=(self.autopilot_version(),))
        return M.MAV_RESULT_DENIED

    def _set_armed(self, armed: bool) -> None:
        self.armed = armed
        flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        self.link.set_status(base_mode=flags, system_status=M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY)

    def _arm(self, req, now):
        self._set_armed(req.params[0] == 1.0)
        return M.MAV_RESULT_ACCEPTED

    def start(self) -> "VehicleShell":
        self._thread = threading.Thread(target=self._run, name=f"vehicle-shell-{self.sysid}", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            self.driver.step(0.002)

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(5)
        self.conn.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def main(argv=None) -> None:
    import argparse
    ap = argparse.ArgumentParser(description="one MAVLink vehicle shell on udpin:127.0.0.1:PORT; prints the port")
    ap.add_argument("port", type=int, nargs="?", default=0)
    ap.add_argument("--item-timeout", type=float, default=0.25)
    ap.add_argument("--retries", type=int, default=5)
    ap.add_argument("--capacity", type=int, default=1000)
    a = ap.parse_args(argv)
    shell = VehicleShell(a.port, item_timeout=a.item_timeout, retries=a.retries, capacity=a.capacity)
    print(shell.port, flush=True)
    try:
        while True:
            shell.driver.step(0.002)
    except KeyboardInterrupt:
        pass
    finally:
        shell.conn.close()


if __name__ == "__main__":  # pragma: no cover
    main()
