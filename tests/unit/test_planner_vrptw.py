"""bench/vrptw.py's mapping of the published VRPTW tables onto our model: a best-known solution,
scored by our evaluator on the mapped instance, keeps every time window, capacity and the depot's
horizon and costs exactly its published figure (DIMACS truncation). If ready times, deadlines
(due date + service), endurance or the rounding were mapped wrongly, these would not hold."""
import importlib.util
import sys
from pathlib import Path

import pytest

from groundstation.planner import evaluate

ROOT = Path(__file__).resolve().parents[2]


def vrptw():
    if "bench_vrptw" not in sys.modules:          # its dataclass needs its module registered
        spec = importlib.util.spec_from_file_location("bench_vrptw", ROOT / "bench" / "vrptw.py")
        sys.modules["bench_vrptw"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules["bench_vrptw"])
    return sys.modules["bench_vrptw"]


def sol_routes(path: Path) -> list[list[int]]:
    """A VRPLIB .sol's routes as target indices (customer k is node k + 1, our target k - 1)."""
    return [[int(x) - 1 for x in line.split(":")[1].split()]
            for line in path.read_text().splitlines() if line.startswith("Route")]


@pytest.mark.parametrize("name", ["C1_10_1", "R1_10_1", "RC1_10_1"])
def test_a_best_known_solution_is_feasible_and_costs_its_published_figure(name):
    bench = vrptw()
    path = bench.DATA / "gh1000" / f"{name}.vrp.gz"
    v = bench.read_vrplib(path)
    inst = bench.instance(v)
    routes = sol_routes(path.with_name(f"{name}.sol"))
    assert len(routes) <= v.vehicles and sorted(x for r in routes for x in r) == list(range(inst.n))
    p = evaluate(inst, routes + [[] for _ in range(v.vehicles - len(routes))], objective="distance",
                 with_paths=False)
    assert p.feasible, (p.late_targets, p.over_capacity, p.over_endurance)
    assert p.total_distance == pytest.approx(v.bks, abs=0.05)


def test_solomon_files_read_with_their_fleet_capacity_and_optimum():
    bench = vrptw()
    files = bench.files(None, None, "solomon")
    assert len(files) == 29
    groups = {bench.group(p.name.split(".")[0]) for p in files}
    assert groups == {"R1", "C1", "RC1"}
    for p in files:
        v = bench.read_solomon(p)
        assert (len(v.xy), v.vehicles, v.capacity) == (101, 25, 200.0)
        assert v.bks is not None and v.bks > 0
        assert v.service[0] == 0 and (v.ready <= v.due).all()
    r101 = bench.read_solomon(bench.DATA / "solomon" / "R101.txt.gz")
    assert (r101.xy[0].tolist(), r101.due[0], r101.bks) == ([35.0, 35.0], 230.0, 1637.7)
    assert bench.scenario(r101).uav_types[0].endurance == 230.0


def test_two_parts_share_the_instances_and_their_rows_combine_into_the_group_means(tmp_path):
    bench = vrptw()
    every = bench.files(None, None, "gh1000")
    one, two = bench.share(every, "1/2"), bench.share(every, "2/2")
    assert sorted(one + two) == sorted(every) and not set(one) & set(two)
    assert [sum(bench.group(p.name.split(".")[0]) == g for p in one) for g in ("C1", "R1", "RC1")] == [5, 5, 5]
    with pytest.raises(ValueError):
        bench.share(every, "3/2")
    v = bench.read_vrplib(bench.DATA / "gh1000" / "R1_10_1.vrp.gz")
    rows = [bench.line(v, {"ours": (v.bks * 1.05, True, 60.0), "pyvrp": (v.bks * 1.03, True, 60.0),
                           "ortools": (v.bks * 1.4, False, 60.0)}),
            bench.line(v, {"ours": (v.bks * 1.01, True, 60.0)})]
    (tmp_path / "a.txt").write_text("# header\n" + rows[0] + "\n")
    (tmp_path / "b.txt").write_text(rows[1] + "\n")
    gaps = bench.combine([str(tmp_path / "a.txt"), str(tmp_path / "b.txt")])
    assert set(gaps) == {"R1"} and set(gaps["R1"]) == {"ours", "pyvrp"}      # an infeasible plan has no gap
    assert gaps["R1"]["ours"] == pytest.approx([5.0, 1.0], abs=0.01)
    assert gaps["R1"]["pyvrp"] == pytest.approx([3.0], abs=0.01)
