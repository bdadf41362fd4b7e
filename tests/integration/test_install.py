"""Install anywhere: the project built and installed as a wheel (`pip install`, not editable) into a fresh
virtualenv, then `swarm plan demo` and `swarm demo` from an empty directory - the shipped scenarios come
from the package, the recording goes to ./logs of that directory, nothing reads the source tree.

The new virtualenv sees the test environment's third-party packages through a .pth line (numpy, scipy,
Zenoh, ... are pip's business and already checked by the rest of the suite); the project itself is the
wheel built from a copy of the source tree."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SKIP = shutil.ignore_patterns(".venv", ".git", "logs", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
                              ".hypothesis", "*.mcap")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=SKIP)
    wheels = tmp / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels),
                    str(src)],
                   check=True, timeout=300, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)      # installed into by this pip (`pip --python`)
    py = env_dir / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    (Path(site) / "zz_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index", "-q",
                    *map(str, wheels.glob("*.whl"))], check=True, timeout=300, stdout=subprocess.DEVNULL,
                   stderr=subprocess.PIPE)
    empty = tmp / "empty"
    empty.mkdir()
    return env_dir, empty


def swarm(installed, *args, timeout=300):
    env_dir, cwd = installed
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(env_dir / "bin" / "swarm"), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_installed_package_plans_and_flies_the_demo_from_an_empty_directory(installed):
    """One test (one install): under pytest-xdist a module fixture is built once per worker."""
    env_dir, cwd = installed
    r = subprocess.run([str(env_dir / "bin" / "python"), "-c", "import groundstation; print(groundstation.__file__)"],
                       cwd=cwd, capture_output=True, text=True, check=True)
    assert str(env_dir) in r.stdout and str(ROOT) not in r.stdout      # its own files, not the source tree
    r = swarm(installed, "--version")
    assert r.returncode == 0 and r.stdout.startswith("swarm ")
    r = swarm(installed, "plan", "demo", "--json", "--iterations", "2000")
    assert r.returncode in (0, 1), r.stderr              # 1 would be a late plan, not a missing file
    assert json.loads(r.stdout.strip().splitlines()[-1])["routes"]
    r = swarm(installed, "demo", "--json", "-q", "--speed", "20", "--iterations", "2000", "--horizon", "60")
    assert r.returncode in (0, 1), r.stderr              # 1: the first minute of the mission only (the demo
    #                                                      itself is flown whole by test_run_demo)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["scenario"] == "demo" and out["targets"] == 20
    mcap = cwd / out["mcap"]                              # (relative paths are the cwd's)
    assert mcap.parent.resolve() == (cwd / "logs").resolve() and mcap.is_file()   # ./logs of that directory
    r = swarm(installed, "run", "no-such-scenario")
    assert r.returncode == 2 and "Traceback" not in r.stderr
