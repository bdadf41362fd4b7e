"""QGC WPL 110 and .plan JSON: parse what QGroundControl/MAVProxy write, round trips, clear errors."""
import json
import math

import pytest

from groundstation import missionfile as mf
from swarmlink.mavlink.items import mavlink as M

# As MAVProxy's `wp save` writes it (tabs; item 0 = home, absolute frame).
WPL = """QGC WPL 110
0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t47.397742\t8.545594\t488.000000\t1
1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t30.000000\t1
2\t0\t3\t16\t5.000000\t0.000000\t0.000000\tnan\t47.398100\t8.546100\t30.000000\t1
3\t0\t2\t178\t1.000000\t12.000000\t-1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
4\t0\t3\t21\t0.000000\t0.000000\t0.000000\t0.000000\t47.397742\t8.545594\t0.000000\t1
"""


def test_parse_mavproxy_wpl():
    f = mf.parse_wpl(WPL)
    assert len(f.mission) == 5
    home, wp, cs = f.mission[0], f.mission[2], f.mission[3]
    assert home.current == 1 and home.frame == 0 and home.x == 473977420 and home.y == 85455940 and home.z == 488
    assert wp.param1 == 5 and math.isnan(wp.param4) and wp.x == 473981000
    assert cs.frame == M.MAV_FRAME_MISSION and cs.param2 == 12.0


def test_wpl_round_trip_exact(tmp_path):
    f = mf.parse_wpl(WPL)
    p = tmp_path / "m.waypoints"
    mf.write(p, f)
    g = mf.read(p)
    for a, b in zip(f.mission, g.mission):
        assert a.x == b.x and a.y == b.y and a.command == b.command and a.z == b.z
        assert (a.param4 == b.param4) or (math.isnan(a.param4) and math.isnan(b.param4))
    assert p.read_text().startswith("QGC WPL 110\n0\t1\t0\t16\t")


@pytest.mark.parametrize("text, msg", [
    ("", "not a QGC WPL"),
    ("QGC WPL 120\n", "unsupported WPL version"),
    ("QGC WPL 110\n0 1 0 16 0 0 0\n", ":2: expected 12 fields"),
    ("QGC WPL 110\n1\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "sequence number 1, expected 0"),
    ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\tabc\t2\t3\t1\n", ":2:"),
    ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\t1e10\t2\t3\t1\n", ":2: coordinate 10000000000.0 is out of range"),
    ("QGC WPL 110\n0\t0\t3\t70000\t0\t0\t0\t0\t1\t2\t3\t1\n", ":2: frame, command"),
])
def test_wpl_errors(text, msg):
    with pytest.raises(mf.MissionFileError, match=msg):
        mf.parse_wpl(text)


PLAN = {
    "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
    "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
                "plannedHomePosition": [47.397742, 8.545594, 488],
                "items": [
                    {"type": "SimpleItem", "autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
                     "params": [0, 0, 0, None, 47.397742, 8.545594, 30], "AltitudeMode": 1, "Altitude": 30},
                    {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
                     "params": [0, 0, 0, None, 47.3985, 8.5462, 30]}]},
    "geoFence": {"version": 2, "circles": [{"inclusion": False, "version": 1,
                                            "circle": {"center": [47.3979, 8.5459], "radius": 20}}],
                 "polygons": [{"inclusion": True, "version": 1,
                               "polygon": [[47.39, 8.54], [47.40, 8.54], [47.40, 8.55], [47.39, 8.55]]}]},
    "rallyPoints": {"version": 2, "points": [[47.3978, 8.5457, 25]]},
}


def test_parse_qgc_plan():
    f = mf.parse_plan(json.dumps(PLAN))
    assert [i.command for i in f.mission] == [16, 22, 16] and f.mission[0].x == 473977420
    assert math.isnan(f.mission[1].param4) and f.mission[2].x == 473985000
    assert [i.command for i in f.fence] == [5001] * 4 + [5004]
    assert f.fence[0].param1 == 4 and f.fence[4].param1 == 20 and all(i.mission_type == 1 for i in f.fence)
    assert f.rally[0].command == M.MAV_CMD_NAV_RALLY_POINT and f.rally[0].z == 25 and f.rally[0].mission_type == 2
    assert [i.seq for i in f.fence] == list(range(5))


def test_plan_round_trip(tmp_path):
    f = mf.parse_plan(json.dumps(PLAN))
    p = tmp_path / "m.plan"
    mf.write(p, f)
    g = mf.read(p)
    assert [(i.command, i.x, i.y) for i in g.mission] == [(i.command, i.x, i.y) for i in f.mission]
    assert [(i.command, i.x, i.y, i.param1) for i in g.fence] == [(i.command, i.x, i.y, i.param1) for i in f.fence]
    assert g.rally == f.rally
    doc = json.loads(p.read_text())
    assert doc["mission"]["items"][0]["params"][3] is None and len(doc["mission"]["items"]) == 2


def test_plan_errors(tmp_path):
    with pytest.raises(mf.MissionFileError, match="not JSON"):
        mf.parse_plan("{")
    with pytest.raises(mf.MissionFileError, match="fileType"):
        mf.parse_plan("{}")
    bad = dict(PLAN, mission={"items": [{"type": "ComplexItem", "complexItemType": "survey"}]})
    with pytest.raises(mf.MissionFileError, match="complex item 'survey'"):
        mf.parse_plan(json.dumps(bad))
    bad = dict(PLAN, mission={"items": [{"type": "SimpleItem", "command": 16}]})
    with pytest.raises(mf.MissionFileError, match="malformed plan"):
        mf.parse_plan(json.dumps(bad))
    bad = dict(PLAN, mission={"items": [{"type": "SimpleItem", "command": 99999, "frame": 3,
                                         "params": [0, 0, 0, 0, 1, 2, 3]}]})
    with pytest.raises(mf.MissionFileError, match="command 99999 out of range"):
        mf.parse_plan(json.dumps(bad))
    with pytest.raises(mf.MissionFileError, match="cannot read"):
        mf.read(tmp_path / "missing.plan")
    with pytest.raises(mf.MissionFileError, match="use a .plan"):
        mf.write(tmp_path / "x.txt", mf.parse_plan(json.dumps(PLAN)))


def test_home_seam_per_autopilot():
    f = mf.parse_wpl(WPL)
    assert mf.to_vehicle(f.mission, M.MAV_AUTOPILOT_ARDUPILOTMEGA) == f.mission
    px4 = mf.to_vehicle(f.mission, M.MAV_AUTOPILOT_PX4)
    assert len(px4) == 4 and [i.seq for i in px4] == [0, 1, 2, 3] and px4[0].command == 22
    back = mf.from_vehicle(px4, M.MAV_AUTOPILOT_PX4)
    assert len(back) == 5 and back[0].current == 1 and back[1:] == tuple(i for i in f.mission[1:])
    assert mf.from_vehicle(f.mission, M.MAV_AUTOPILOT_ARDUPILOTMEGA) == f.mission
