"""`swarm replay` on real recordings: JSON equal to the run's, tlog read back by pymavlink, plot, damage."""
import json
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from groundstation.cli import main
from record_synth import SynthSpec, raw_frames, synth_run


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("replay") / "run.mcap")
    return path, synth_run(path, SynthSpec(vehicles=4, targets=9, seed=3), chunk_size=64 * 1024)  # several chunks


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def test_replay_json_equals_the_runs_own_json(run, capsys):
    path, res = run
    assert main(["replay", path, "--json"]) == 0
    got = last_json(capsys.readouterr().out)
    assert got == res.expected == res.live
    assert list(got) == ["scenario", "vehicles", "targets", "targets_completed", "late_targets",
                         "collaboration_requests", "collaborations_granted", "sim_time_s", "wall_time_s",
                         "mcap", "messages_recorded", "planned_vs_flown"]


def test_human_summary(run, capsys):
    path, _ = run
    assert main(["replay", path]) == 0
    out = capsys.readouterr().out
    assert "complete" in out and "UAV 4:" in out and "LATE by" in out
    assert "(for UAV 1)" in out and "Collaboration: 1 requests, 1 granted" in out
    assert "uav1 rx:" in out and "Result: 9/9 targets completed, 1 late" in out


def test_tlog_export_reads_back_with_pymavlink_with_the_same_count(run, tmp_path, capsys):
    path, _ = run
    out = str(tmp_path / "run.tlog")
    assert main(["replay", path, "--tlog", out]) == 0
    frames = [m for _, m, _ in raw_frames(path)]
    mlog = mavutil.mavlink_connection(out)
    n, types, last_ts = 0, set(), 0.0
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        assert m.get_type() != "BAD_DATA"
        assert m._timestamp >= last_ts
        last_ts = m._timestamp
        types.add(m.get_type())
        n += 1
    assert n == len(frames) > 0
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= types
    assert abs(last_ts - max(f.log_time for f in frames) / 1e9) < 1e-3
    # filtered: one link, received only
    out2 = str(tmp_path / "uav1.tlog")
    assert main(["replay", path, "--tlog", out2, "--link", "uav1", "--direction", "rx"]) == 0
    assert "wrote" in capsys.readouterr().err
    mlog = mavutil.mavlink_connection(out2)
    srcs = set()
    while (m := mlog.recv_match()) is not None:
        srcs.add(m.get_srcSystem())
    assert srcs == {1}


def test_plot_writes_a_png(run, tmp_path):
    path, _ = run
    out = tmp_path / "run.png"
    assert main(["replay", path, "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20000


def test_truncated_recording_summarises_what_was_read(run, tmp_path, capsys):
    path, res = run
    data = open(path, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 3])
    assert main(["replay", str(cut), "--json"]) == 1
    io = capsys.readouterr()
    got = last_json(io.out)
    assert "truncated" in io.err and "summarising the" in io.err
    assert 0 < got["messages_recorded"] < res.expected["messages_recorded"]
    assert got["vehicles"] == 4 and got["mcap"] == str(cut)


def test_not_a_recording_is_a_clear_error(tmp_path, capsys):
    p = tmp_path / "x.mcap"
    p.write_text("hello")
    assert main(["replay", str(p)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.mcap")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_check_on_a_recording_without_agents(run, capsys):
    path, _ = run
    assert main(["replay", path, "--check"]) == 0
    assert "check:" in capsys.readouterr().out
