"""emulator.process.EmulatorProcess: the emulator in a child process, as `swarm run` starts it past 16 vehicles."""
from __future__ import annotations

import signal
import socket
import sys
import time
from pathlib import Path

import pytest

from emulator import EmulatorConfig, grid
from emulator.config import ConfigError
from emulator.process import EmulatorProcess, EmulatorProcessError
from swarmlink.mavlink.items import mavlink as M

sys.path.insert(0, str(Path(__file__).parent))
from test_emulator_fleet import RawGcs  # noqa: E402


def _heartbeat_from(addr, sysid, timeout=20.0):
    g = RawGcs(addr)
    try:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            g.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            hb = next((m for m in g.recv_all(0.2) if m.get_type() == "HEARTBEAT"), None)
            if hb is not None:
                return hb.get_srcSystem()
        return None
    finally:
        g.close()


def test_child_serves_vehicles_ignores_ctrl_c_and_is_reaped():
    emu = EmulatorProcess(EmulatorConfig(vehicles=grid(3), base_ports=(0,)), speed=5).start()
    try:
        proc = emu.proc
        assert emu.running and emu.address(3)[0] == "127.0.0.1"
        assert _heartbeat_from(emu.address(3), 3) == 3
        proc.send_signal(signal.SIGINT)            # a terminal's Ctrl-C reaches the whole group:
        time.sleep(0.3)                            # the parent decides when the child stops
        assert proc.poll() is None
        with pytest.raises(KeyError):
            emu.address(7)
    finally:
        emu.stop()
    assert proc.returncode == 0 and not emu.running and emu.error is None
    assert emu.stats["stopped"] > 0 and emu.stats["rx"] > 0
    emu.stop()                                     # idempotent


def test_child_stops_when_its_parent_goes_away():
    emu = EmulatorProcess(EmulatorConfig(vehicles=grid(1), base_ports=(0,))).start()
    proc = emu.proc
    try:
        proc.stdin.close()                         # what the OS does when the parent dies
        assert proc.wait(15) == 0
    finally:
        emu.stop()


def test_bad_config_and_busy_port_are_clear_errors():
    with pytest.raises(ConfigError, match="tick"):
        EmulatorProcess(EmulatorConfig(vehicles=grid(1), base_ports=(0,), tick=-1.0)).start()
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    try:
        emu = EmulatorProcess(EmulatorConfig(vehicles=grid(1), base_ports=(busy.getsockname()[1],)))
        with pytest.raises(EmulatorProcessError, match="cannot bind"):
            emu.start()
        assert emu.proc is None                    # reaped
    finally:
        busy.close()
