"""Scenario loading: every validation rule names file, table, key; round trip is exact."""
from __future__ import annotations

import glob
import math
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from groundstation import scenario as sc

ROOT = Path(__file__).resolve().parents[2]

GOOD = """
[mission]
name = "t"
origin = { lat = 47.397742, lon = 8.545594, alt = 488.0 }

[[uav_type]]
name = "fast"
cruise_speed = 12.0
max_accel = 3.0
detect = 5.0
handle = 10.0
assess = 8.0

[[uav]]
id = 1
type = "fast"
start = [0.0, 0.0, 30.0]

[[uav]]
id = 2
type = "fast"
start = [10.0, 0.0, 30.0]

[[target]]
id = 1
position = [120.0, 40.0, 30.0]
deadline = 300.0

[[obstacle]]
min = [50.0, 10.0, 0.0]
max = [70.0, 30.0, 60.0]

[[disturbance]]
uav = 2
at = 120.0
kind = "hold"
duration = 60.0
"""


def load_text(tmp_path: Path, text: str) -> sc.Scenario:
    f = tmp_path / "s.toml"
    f.write_text(text)
    return sc.load(f)


def expect_error(tmp_path: Path, text: str, where: str, problem: str) -> sc.ScenarioError:
    with pytest.raises(sc.ScenarioError) as ei:
        load_text(tmp_path, text)
    e = ei.value
    assert e.source.endswith("s.toml")
    assert where in e.where, e
    assert problem in e.problem, e
    assert str(e).startswith(str(tmp_path / "s.toml"))
    return e


def test_good_scenario_loads_typed_and_immutable(tmp_path):
    s = load_text(tmp_path, GOOD)
    assert s.mission.name == "t" and s.mission.end == "loiter"
    assert s.uavs[0].start == (0.0, 0.0, 30.0)
    assert s.type_of(1).work_time == 23.0
    assert s.targets[0].deadline == 300.0
    assert s.disturbances[0].kind == "hold"
    with pytest.raises(Exception):
        s.uavs[0].id = 5  # frozen


@pytest.mark.parametrize("old,new,where,problem", [
    ('deadline = 300.0', 'deadline = 300.0\ncolour = "red"', "[[target]] #1 key 'colour'", "unknown key"),
    ('[[obstacle]]', '[[obstacles]]', "[obstacles]", "unknown table"),
    ('id = 1\nposition', 'position', "[[target]] #1 key 'id'", "missing required key"),
    ('detect = 5.0\n', '', "[[uav_type]] #1 key 'detect'", "missing required key"),
    ('deadline = 300.0', 'deadline = "soon"', "[[target]] #1 key 'deadline'", "finite number"),
    ('start = [0.0, 0.0, 30.0]', 'start = [0.0, 30.0]', "[[uav]] #1 key 'start'", "[x, y, z]"),
    ('id = 2\ntype', 'id = 1\ntype', "[[uav]] #2 key 'id'", "duplicate UAV id 1"),
    ('id = 2\ntype = "fast"', 'id = 2\ntype = "slow"', "[[uav]] #2 key 'type'", "unknown UAV type 'slow'"),
    ('cruise_speed = 12.0', 'cruise_speed = 0.0', "[[uav_type]] #1 key 'cruise_speed'", "must be positive"),
    ('handle = 10.0', 'handle = -1.0', "[[uav_type]] #1 key 'handle'", "must be positive"),
    ('deadline = 300.0', 'deadline = 0', "[[target]] #1 key 'deadline'", "must be positive"),
    ('position = [120.0, 40.0, 30.0]', 'position = [60.0, 20.0, 30.0]', "[[target]] #1 key 'position'",
     "inside obstacle #1"),
    ('start = [10.0, 0.0, 30.0]', 'start = [55.0, 15.0, 30.0]', "[[uav]] #2 key 'start'", "inside obstacle #1"),
    ('id = 1\ntype', 'id = 300\ntype', "[[uav]] #1 key 'id'", "1..255"),
    ('id = 1\ntype', 'id = true\ntype', "[[uav]] #1 key 'id'", "expected an integer"),
    ('uav = 2\n', 'uav = 9\n', "[[disturbance]] #1 key 'uav'", "no UAV with id 9"),
    ('kind = "hold"', 'kind = "gust"', "[[disturbance]] #1 key 'kind'", "must be one of"),
    ('duration = 60.0\n', '', "[[disturbance]] #1 key 'duration'", "required for kind 'hold'"),
    ('max = [70.0, 30.0, 60.0]', 'max = [40.0, 30.0, 60.0]', "[[obstacle]] #1 key 'max'", "must exceed min"),
    ('alt = 488.0', 'alt = 488.0, height = 3', "[mission] key 'origin'", "unknown key"),
    ('name = "t"', 'name = "t"\nend = "crash"', "[mission] key 'end'", "must be one of"),
])
def test_each_validation_error_names_table_and_key(tmp_path, old, new, where, problem):
    assert old in GOOD
    expect_error(tmp_path, GOOD.replace(old, new, 1), where, problem)


def test_duplicate_target_ids(tmp_path):
    text = GOOD + '\n[[target]]\nid = 1\nposition = [0.0, 90.0, 30.0]\ndeadline = 100.0\n'
    expect_error(tmp_path, text, "[[target]] #2 key 'id'", "duplicate target id 1")


def test_not_toml_and_missing_file(tmp_path):
    expect_error(tmp_path, "[mission\nname=", "file", "not valid TOML")
    with pytest.raises(sc.ScenarioError, match="cannot read"):
        sc.load(tmp_path / "nope.toml")


def test_missing_mission_and_single_table_instead_of_array(tmp_path):
    expect_error(tmp_path, GOOD.replace("[mission]", "[other]"), "[other]", "unknown table")
    bad = GOOD.replace("[[obstacle]]", "[obstacle]")
    expect_error(tmp_path, bad, "[[obstacle]]", "array of tables")


@pytest.mark.parametrize("path", sorted(glob.glob(str(ROOT / "missions" / "*.toml"))))
def test_shipped_scenarios_load_and_round_trip(path):
    s = sc.load(path)
    assert sc.loads(sc.dumps(s)) == s
    assert all(t.deadline > 0 for t in s.targets)


def test_shipped_scenario_sizes():
    sizes = {Path(p).stem: sc.load(p) for p in glob.glob(str(ROOT / "missions" / "*.toml"))}
    assert [len(sizes[f"sn{i}"].targets) for i in range(1, 6)] == [3, 4, 5, 10, 12]
    assert all(len(sizes[f"sn{i}"].uavs) == 2 for i in range(1, 6))
    demo = sizes["demo"]
    assert len(demo.uavs) == 5 and len({u.type for u in demo.uavs}) >= 2 and len(demo.targets) == 20
    assert demo.obstacles and demo.disturbances
    assert len(sizes["stress"].uavs) == 50 and len(sizes["stress"].targets) == 1000


def test_generator_is_deterministic(tmp_path):
    """missions/generate.py reproduces the shipped files byte for byte."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("gen", ROOT / "missions" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    gen.HERE = tmp_path
    gen.main()
    for f in tmp_path.glob("*.toml"):
        assert f.read_text() == (ROOT / "missions" / f.name).read_text(), f.name


finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(finite, finite, st.floats(0, 200), st.floats(1, 1e5)), min_size=1, max_size=8))
def test_round_trip_property(targets):
    s = sc.Scenario(
        mission=sc.Mission(name='q"uote\\', origin=sc.Origin(1.5, -2.25, 10.0), end="return"),
        uav_types=(sc.UavType("a", 1.0, 2.0, 3.0, 4.0, 5.0),),
        uavs=(sc.Uav(1, "a", (0.0, 0.0, 0.0)),),
        targets=tuple(sc.Target(i + 1, (x, y, z), d) for i, (x, y, z, d) in enumerate(targets)),
        disturbances=(sc.Disturbance(uav=1, at=3.0, kind="slow", duration=4.0, factor=0.5),))
    back = sc.loads(sc.dumps(s))
    assert back == s
    assert all(math.isclose(a.deadline, b.deadline) for a, b in zip(back.targets, s.targets))


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=300))
def test_loader_never_raises_anything_but_scenario_error(text):
    try:
        sc.loads(text)
    except sc.ScenarioError:
        pass


def run_swarm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "groundstation", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


def test_cli_bad_scenario_exits_2_without_traceback(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace('id = 2\ntype = "fast"', 'id = 2\ntype = "slow"'))
    r = run_swarm("plan", str(f))
    assert r.returncode == 2, r
    assert "Traceback" not in r.stderr
    assert "bad.toml: [[uav]] #2 key 'type': unknown UAV type 'slow'" in r.stderr


def test_cli_help_lists_every_subcommand(capsys):
    r = run_swarm("--help")                      # the installed entry point, as a user starts it
    assert r.returncode == 0
    from groundstation.cli import main
    for name in ("plan", "emulate", "run", "demo", "replay", "mission", "conformance", "status"):
        assert name in r.stdout
        with pytest.raises(SystemExit) as end:   # the same parser in this process: no start-up per subcommand
            main([name, "--help"])
        assert end.value.code == 0 and "usage: swarm" in capsys.readouterr().out
