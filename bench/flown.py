"""Planned = flown, measured on a run's own recording (issue 19, part 0).

Flies held-out scenarios (generated like the shipped ones, with seeds they do not use) through the real
`swarm run` (embedded emulator, agents, Zenoh hub, recorder), undisturbed and without collaboration,
and reads each target's planned and flown end back from the recording with `swarm replay --json`
(`planned_vs_flown`). Three scenarios:

  holdout    12 targets, 3 UAVs (fast, heavy, scout), no ready times
  mixed      the same targets; a UAV type with fractional work times (6.8 s) on ArduPilot (flown as
             7 s: whole-second holds) and one on PX4 (6.8 s), so hold rounding is exercised
  ready      the mixed fleet, four targets with a ready time after their planned arrival: waits
             flown as NAV_DELAY items

Pass: every target's flown end within --tolerance (default 1%) of its planned end. `--base DIR` also
flies each scenario with another checkout (e.g. `git worktree add /tmp/base <commit>`; its own venv's
python with --base-python), replayed by this checkout's reader (older recordings: the plan's end),
printed side by side.

    flock /tmp/bench.lock .venv/bin/python bench/flown.py [--speed 20] [--base DIR --base-python PY] [--json]
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from groundstation.planner import plan  # noqa: E402
from groundstation.scenario import UavType, dumps  # noqa: E402

SEED, N_UAVS, N_TARGETS, SIZE = 1919, 3, 12, 400.0      # seed 1919 is none of missions/generate.py's


def generator():
    spec = importlib.util.spec_from_file_location("mission_generate", ROOT / "missions" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def scenarios() -> dict:
    gen = generator()
    base = gen.make("holdout", seed=SEED, n_uavs=N_UAVS, n_targets=N_TARGETS, size=SIZE,
                    type_cycle=["fast", "heavy", "scout"], stretch=1.6)
    odd = dict(cruise_speed=10.0, max_accel=2.5, detect=2.4, handle=3.3, assess=1.1)     # 6.8 s of work
    types = base.uav_types + (UavType("odd_ap", autopilot="ardupilot", **odd),
                              UavType("odd_px4", autopilot="px4", **odd))
    uavs = (base.uavs[0], dataclasses.replace(base.uavs[1], type="odd_ap"),
            dataclasses.replace(base.uavs[2], type="odd_px4"))
    mixed = dataclasses.replace(base, mission=dataclasses.replace(base.mission, name="holdout-mixed"),
                                uav_types=types, uavs=uavs)
    # ready times: four targets become workable only 20 s after the plan would reach them
    p = plan(mixed, objective="deadline", seed=0, max_iter=20000)
    starts = {v.target: v.start for r in p.routes for v in r.schedule}
    chosen = sorted(starts, key=lambda t: starts[t])[1::3][:4]
    targets = tuple(dataclasses.replace(t, ready=round(starts[t.id] + 20.0, 1), deadline=t.deadline + 40.0)
                    if t.id in chosen else t for t in mixed.targets)
    ready = dataclasses.replace(mixed, mission=dataclasses.replace(mixed.mission, name="holdout-ready"),
                                targets=targets)
    return {"holdout": base, "mixed": mixed, "ready": ready}


def fly(python: str, root: Path, scenario_file: Path, mcap: Path, speed: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    t0 = time.monotonic()
    r = subprocess.run([python, "-m", "groundstation", "run", str(scenario_file), "--json", "--no-collab",
                        "--speed", str(speed), "--record", str(mcap), "-q"],
                       capture_output=True, text=True, cwd=str(root), env=env, timeout=900)
    if r.returncode not in (0, 1):
        raise RuntimeError(f"swarm run {scenario_file.name} with {root}: exit {r.returncode}: {r.stderr[-1500:]}")
    ran = json.loads(r.stdout.strip().splitlines()[-1])
    # the recording read back by this checkout's replay (the figure comes from the recording alone)
    rp = subprocess.run([sys.executable, "-m", "groundstation", "replay", str(mcap), "--json"],
                        capture_output=True, text=True, cwd=str(ROOT), timeout=300)
    if rp.returncode != 0:
        raise RuntimeError(f"swarm replay {mcap}: exit {rp.returncode}: {rp.stderr[-1500:]}")
    replayed = json.loads(rp.stdout.strip().splitlines()[-1])
    return {"run": ran, "replay": replayed, "wall_s": round(time.monotonic() - t0, 1)}


def waits(sc) -> int:
    p = plan(sc, objective="deadline", seed=0, max_iter=100000)
    return sum(1 for r in p.routes for v in r.schedule if v.wait > 0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speed", type=float, default=20.0)
    ap.add_argument("--tolerance", type=float, default=0.01, help="largest relative error that passes")
    ap.add_argument("--only", choices=("holdout", "mixed", "ready"), action="append")
    ap.add_argument("--base", type=Path, help="another checkout to fly the same scenarios with (before)")
    ap.add_argument("--base-python", default=sys.executable)
    ap.add_argument("--keep", type=Path, help="keep the scenarios and recordings in this folder")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a scenario misses the tolerance "
                    "(without it only a run that fails does: a loaded machine's clock estimates are noisier)")
    a = ap.parse_args(argv)
    out_dir = a.keep or Path(tempfile.mkdtemp(prefix="flown-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    results, ok = {}, True
    for name, sc in scenarios().items():
        if a.only and name not in a.only:
            continue
        f = out_dir / f"{name}.toml"
        f.write_text(dumps(sc))
        row = {"targets": len(sc.targets), "uavs": len(sc.uavs), "planned_waits": waits(sc)}
        for who, python, root in [("after", sys.executable, ROOT)] + \
                ([("before", a.base_python, a.base.resolve())] if a.base else []):
            res = fly(python, root, f, out_dir / f"{name}-{who}.mcap", a.speed)
            pvf = res["replay"]["planned_vs_flown"]
            row[who] = {"done": res["run"]["targets_completed"], "late": res["run"]["late_targets"],
                        "max_relative_error": pvf["max_relative_error"],
                        "median_relative_error": pvf["median_relative_error"], "max_error_s": pvf["max_error_s"],
                        "replay_equals_run": who != "after" or res["replay"] == res["run"],
                        "wall_s": res["wall_s"], "per_target": pvf["targets"]}
            if who == "after":
                ok &= (res["run"]["targets_completed"] == len(sc.targets) and row[who]["replay_equals_run"]
                       and pvf["max_relative_error"] is not None and pvf["max_relative_error"] <= a.tolerance)
        results[name] = row
    if a.json:
        print(json.dumps({"speed": a.speed, "tolerance": a.tolerance, "pass": ok, "scenarios": results,
                          "files": str(out_dir)}))
        return 0 if ok or not a.strict else 1
    print(f"planned vs flown end, from each run's recording (swarm run --no-collab --speed {a.speed:g}); "
          f"files in {out_dir}")
    print(f"{'scenario':<9} {'code':<7} {'done':>5} {'late':>4} {'waits':>5} {'max rel':>8} {'median':>8} "
          f"{'max s':>6} {'wall s':>7}")
    for name, row in results.items():
        for who in ("before", "after"):
            if who in row:
                w = row[who]
                mx = "-" if w["max_relative_error"] is None else f"{100 * w['max_relative_error']:.2f}%"
                md = "-" if w["median_relative_error"] is None else f"{100 * w['median_relative_error']:.2f}%"
                print(f"{name:<9} {who:<7} {w['done']:>2}/{row['targets']:<2} {w['late']:>4} {row['planned_waits']:>5} "
                      f"{mx:>8} {md:>8} {w['max_error_s'] or 0:>6.1f} {w['wall_s']:>7.1f}")
    print(f"{'PASS' if ok else 'FAIL'}: every target's flown end within {100 * a.tolerance:g}% of its planned end "
          f"(load average {os.getloadavg()[0]:.1f})")
    return 0 if ok or not a.strict else 1


if __name__ == "__main__":
    raise SystemExit(main())
