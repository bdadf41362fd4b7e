"""Long fuzz run: the hypothesis properties of tests/security/test_fuzz_*.py with many more examples.

    python bench/fuzz.py [--scale 20] [--seed N]

`make test` runs them derandomized with their base example counts; here every count is multiplied by
--scale and the search is seeded (a fresh seed each run unless --seed), so long runs explore new inputs.
Prints one row per property: its example budget (hypothesis may stop sooner when it has covered the
space), wall seconds, examples per second, outcome.
"""
from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "tests" / "security").glob("test_fuzz_*.py"))
BASE = {  # the base example count of each property (see its @fuzz(n))
    "test_signed_vehicle_rejects_counts_and_keeps_listening": 150,
    "test_unsigned_vehicle_survives_and_keeps_listening": 100,
    "test_parse_datagram_never_raises_and_resets": 200,
    "test_transport_over_udp_drops_hostile_datagrams": 60,
    "test_bad_item_anywhere_is_refused_and_nothing_applied": 150,
    "test_absurd_count_gets_no_space": 100,
    "test_bus_decode_raises_only_decode_error": 200,
    "test_bus_decode_of_mangled_known_types": 150,
    "test_scenario_loader_and_agent_profile_fail_cleanly": 150,
    "test_scenario_text_never_tracebacks": 200,
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=20.0, help="example-count multiplier (default 20)")
    ap.add_argument("--seed", type=int, default=None, help="hypothesis seed (default: random, printed)")
    a = ap.parse_args()
    seed = a.seed if a.seed is not None else random.SystemRandom().randrange(2**32)
    print(f"fuzz: scale x{a.scale:g}, seed {seed}")
    env = {**os.environ, "SWARM_FUZZ_SCALE": str(a.scale), "SWARM_FUZZ_SEED": str(seed)}
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "fuzz.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--hypothesis-seed={seed}",
               f"--junitxml={xml}", *map(str, FILES)]
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        if not xml.exists():
            print(proc.stdout[-3000:], proc.stderr[-3000:])
            return 1
        rows = []
        for case in ET.parse(xml).getroot().iter("testcase"):
            name = case.get("name")
            secs = float(case.get("time", 0))
            failed = case.find("failure") is not None or case.find("error") is not None
            n = int(BASE.get(name, 1) * a.scale) if name in BASE else 1
            res = "FAIL" if failed else "xfail" if case.find("skipped") is not None else "ok"
            rows.append((name, n, secs, res))
    w = max(len(r[0]) for r in rows)
    print(f"{'property':<{w}}  {'max ex.':>8}  {'seconds':>8}  {'ex/s':>7}  result")
    for name, n, secs, res in rows:
        print(f"{name:<{w}}  {n:>8}  {secs:>8.1f}  {n / secs if secs else 0:>7.0f}  {res}")
    print(f"total {sum(r[2] for r in rows):.1f} s, {sum(r[1] for r in rows)} examples, "
          f"{sum(r[3] == 'FAIL' for r in rows)} failing")
    if proc.returncode != 0:
        print(proc.stdout[-4000:])
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
