"""Reattach (groundstation.fleet.resume) and a PX4 mission whose sidecar the resumed ground station does
not have (its agent changed it while no ground station ran): it asks (the plan publication the agents
answer), decodes the mission once the agent's sidecar comes (MissionOps.take_sidecar), and ends with a
FleetError naming the vehicle when no answer comes within SIDECAR_WAIT. The read-back is a real
MissionClient download fed with pymavlink messages; the wall clock is fake."""
from __future__ import annotations

import pytest
from px4_one_vehicle import UAV, OneVehicle, position, px4_mission

from groundstation.fleet.errors import FleetError
from groundstation.fleet.options import FleetOptions
from groundstation.fleet.resume import SIDECAR_WAIT, Reattach, Stage
from groundstation.fleet.state import Targets, Timeline

POS = {t: position(t) for t in (1, 2, 3)}


class Resume(OneVehicle):
    def __init__(self):
        super().__init__()
        self.asked = 0
        self.r = Reattach(self.vehicles, Targets({t: 300.0 for t in POS}, dict(POS)), self.ops, self.log,
                          Timeline(lambda: self.w), FleetOptions(), lambda: self.w, ask=self.ask)

    def ask(self):
        self.asked += 1

    def read(self, items):
        """The vehicle is heard; Reattach downloads its mission (answered message by message)."""
        self.link.heard = True
        self.r.begin()
        self.r.advance()
        self.answer_download(items)
        self.r.advance()


@pytest.fixture
def res():
    r = Resume()
    yield r
    r.close()


def test_the_agents_sidecar_decodes_the_mission_it_changed(res):
    _, planned = px4_mission([1, 2, 3], slack=200.0)
    res.ops.sidecars[UAV] = planned                        # what the dead run knew: the plan's mission
    items, edited = px4_mission([1, 3], slack=200.0)                    # the agent gave target 2 away meanwhile
    res.read(items)
    assert res.r.stage[UAV] is Stage.SIDECAR and res.asked == 1
    res.w += 1.0
    res.r.advance()
    assert res.asked == 1                                  # asked again only every ASK_EVERY s
    assert res.ops.take_sidecar(UAV, edited.to_json())     # the agent's answer on the bus
    res.r.advance()
    assert UAV not in res.r.waiting and UAV in res.r.placing     # decoded: placed at its MISSION_CURRENT
    assert [v.target for v in res.r.placing[UAV].visits] == [1, 3]
    assert any("decoded with the sidecar the agent sent" in s for s in res.log.said)


def test_no_answer_is_an_error_naming_the_vehicle(res):
    items, _ = px4_mission([1, 3], slack=200.0)
    res.read(items)
    assert res.r.stage[UAV] is Stage.SIDECAR
    res.w += SIDECAR_WAIT / 2
    res.r.advance()
    assert res.asked == 2                                  # asked again meanwhile
    res.w += SIDECAR_WAIT
    with pytest.raises(FleetError, match=f"UAV {UAV}: its mission .* its agent sent no sidecar"):
        res.r.advance()
