"""Test fixtures shared across the suites live in tests/fixtures/ (importable by module name)."""
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
# live-run files (groundstation.liverun) of this test process, and of the runs it starts, in a folder of
# its own: parallel test workers and the user's own runs never see each other's
os.environ["SWARM_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="swarm-tests-")

# The suite runs on two workers (pytest-xdist, `make test`), which take tests in collection order: the
# slowest (measured with --durations) go first, so the two workers end together instead of one of them
# starting a minute-long test when everything else is done.
SLOW_FIRST = (
    "tests/integration/test_run_demo.py",
    "tests/integration/test_install.py",
    "tests/integration/test_record_foxglove_live_run.py",
    "tests/integration/test_record_foxglove_run.py",
    "tests/conformance/test_lossy_upload.py",
    "tests/integration/test_replay_run.py",
    "tests/integration/test_replay_check_run.py",
    "tests/integration/test_run_exit_codes.py",
    "tests/integration/test_record_foxglove_live.py",
    "tests/integration/test_agent_cli.py",
    "tests/integration/test_run_resume.py",
    "tests/unit/test_scenario.py",
    "tests/unit/test_planner_solvers.py",
)
# tests sharing one expensive module fixture run on one worker (`--dist loadgroup`), which builds it once
SHARED_FIXTURE = {"tests/integration/test_record_foxglove_live_run.py": "live_run"}


def pytest_collection_modifyitems(config, items):
    import pytest

    def rank(item):
        path = item.nodeid.split("::", 1)[0]
        return SLOW_FIRST.index(path) if path in SLOW_FIRST else len(SLOW_FIRST)
    for item in items:
        fixture = SHARED_FIXTURE.get(item.nodeid.split("::", 1)[0])
        if fixture is not None and fixture in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group(fixture))
    items.sort(key=rank)                    # stable: the order within a rank stays the files' own
