"""runstate.prior_plan: a resumed run scores the dead run's routes again (the planner's evaluator)
instead of annealing while its swarm is unattended; the same routes and figures as the plan they came
from, and None (the planner runs again) for routes that do not fit the scenario."""
from __future__ import annotations

from scenario_files import toml

from groundstation import scenario as sc
from groundstation.fleet.resume import Prior
from groundstation.fleet.runstate import prior_plan
from groundstation.planner import plan

SCENARIO = toml("prior-plan", uavs={u: (0.0, 60.0 * u, 20.0) for u in (1, 2)},
                targets={t: ((40.0 * t, 25.0 * (t % 3), 20.0), 60.0 + 20 * t) for t in range(1, 7)})


def prior(routes, objective="deadline", seed=3) -> Prior:
    return Prior({"clock": {"start_sim": 0.0, "by_uav": {}},
                  "plan": {"seed": seed, "objective": objective, "routes": routes}})


def test_the_dead_runs_routes_scored_again_are_its_plan(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(SCENARIO)
    s = sc.load(path)
    first = plan(s, objective="deadline", seed=3, max_iter=300)
    routes = [[int(r.uav), [int(t) for t in r.targets]] for r in first.routes]
    again = prior_plan(s, prior(routes))
    assert [(r.uav, r.targets) for r in again.routes] == [(r.uav, r.targets) for r in first.routes]
    assert again.late_targets == first.late_targets and again.feasible == first.feasible
    assert abs(again.makespan - first.makespan) < 1e-9 and abs(again.cost - first.cost) < 1e-9
    assert prior_plan(s, prior([[1, [1, 2, 3, 4, 5]], [2, []]])) is None             # target 6 in no route
    assert prior_plan(s, prior([[1, [99]], [2, []]])) is None                       # not the scenario's
    assert prior_plan(s, prior("garbage")) is None
