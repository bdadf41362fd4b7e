"""MissionOps.take_sidecar and the read-back of a PX4 vehicle's mission, in every order they can meet:
the agent's sidecar before the read-back, after it, a stale one (of a mission the vehicle no longer
flies) and one of another mission. The read-back is a real MissionClient download fed with pymavlink
messages; the vehicle is tracked along a mission only with the sidecar that belongs to it."""
from __future__ import annotations

import pytest
from px4_one_vehicle import UAV, OneVehicle, px4_mission


class Run(OneVehicle):
    def read_back(self, items):
        """The vehicle's mission changed on board: MissionOps downloads it (over the real client)."""
        self.ops.reread(UAV)
        self.ops.poll()
        self.answer_download(items)
        self.ops.poll()
        assert not self.ops.busy(UAV)

    def tracked(self):
        s = self.v.tracker.schedule
        return None if s is None else [vis.target for vis in s.visits]


@pytest.fixture
def r():
    run = Run()
    yield run
    run.close()


def test_sidecar_before_the_read_back_is_used_by_it(r):
    items, sc = px4_mission([1, 2])
    assert r.ops.take_sidecar(UAV, sc.to_json())
    assert r.tracked() is None                      # nothing read back yet: nothing to track along
    r.read_back(items)
    assert r.tracked() == [1, 2] and r.ops.sidecars[UAV] == sc


def test_sidecar_after_the_read_back_tracks_the_vehicle_at_once(r):
    items, sc = px4_mission([4])
    r.read_back(items)
    assert r.tracked() is None                      # a PX4 mission alone holds no metadata
    assert r.ops.take_sidecar(UAV, sc.to_json())
    assert r.tracked() == [4]


def test_a_stale_sidecar_is_kept_but_not_used_for_a_newer_mission(r):
    old_items, old_sc = px4_mission([1, 2])
    new_items, new_sc = px4_mission([1, 2, 5], version=2)
    r.read_back(new_items)
    assert r.ops.take_sidecar(UAV, old_sc.to_json())    # late: the mission it belongs to is gone
    assert r.tracked() is None
    assert r.ops.take_sidecar(UAV, new_sc.to_json())
    assert r.tracked() == [1, 2, 5]
    r.read_back(old_items)                          # the agent went back to the older mission: its sidecar
    assert r.tracked() == [1, 2] and r.ops.sidecars[UAV] == old_sc


def test_a_sidecar_of_another_mission_is_never_applied(r):
    items, _ = px4_mission([7])
    _, other = px4_mission([8])
    r.read_back(items)
    assert r.ops.take_sidecar(UAV, other.to_json())
    assert r.tracked() is None
    r.read_back(items)
    assert r.tracked() is None
    assert not r.ops.take_sidecar(UAV, "{not json")
    assert any("sidecar refused" in s for s in r.log.said)
