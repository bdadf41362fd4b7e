"""Clocks map sim time to the wall (injected wall clock, no sleeping); lockstep never moves on its own."""
from __future__ import annotations

import math

import pytest

from emulator import Emulator, EmulatorConfig, LockstepClock, RealClock, grid
from emulator.config import ConfigError, VehicleSpec


class FakeWall:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_real_clock_scales_by_speed():
    w = FakeWall()
    c = RealClock(speed=10.0, wall=w)
    c.start(0.0)
    assert c.wall_deadline(5.0) == pytest.approx(100.5)
    w.t = 130.0
    c.resync(7.0)
    assert c.wall_deadline(8.0) == pytest.approx(130.1)
    fast = RealClock(math.inf, wall=w)
    fast.start(0.0)
    assert fast.wall_deadline(1e6) == w.t
    with pytest.raises(ValueError):
        RealClock(0.0)


def test_lockstep_clock_has_no_deadline_and_step_drives_time_without_a_thread():
    assert LockstepClock().wall_deadline(1.0) is None
    emu = Emulator(EmulatorConfig(vehicles=grid(2), base_ports=(0,)), clock=LockstepClock())
    assert emu.step(10) == pytest.approx(0.5)
    assert emu.advance(1.0) == pytest.approx(1.5)
    assert emu.run_until(lambda e: e.sim_time >= 3.0 - 1e-9, max_sim_s=10, chunk=1)
    assert emu.state(2)["t"] == pytest.approx(3.0)
    with pytest.raises(KeyError):
        emu.state(9)


@pytest.mark.parametrize("cfg,needle", [
    (dict(vehicles=()), "no vehicles"),
    (dict(vehicles=(VehicleSpec(251),)), "outside"),
    (dict(vehicles=(VehicleSpec(1), VehicleSpec(1))), "duplicate"),
    (dict(vehicles=(VehicleSpec(1, cruise_speed=0.0),)), "cruise_speed"),
    (dict(vehicles=(VehicleSpec(1, network=1),)), "no base port"),
])
def test_bad_config_is_a_clear_error(cfg, needle):
    with pytest.raises(ConfigError, match=needle):
        EmulatorConfig(**cfg).validate()
