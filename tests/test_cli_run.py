"""``explog run`` and ``explog sweep`` end to end, and their answers to bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from explog.cli import app
from explog.commands.sweep import parse_seeds
from explog.sweep import is_done, run_sweep, sweep_jobs
from explorer.errors import InputError

runner = CliRunner()


def _explog(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "explog", *args], capture_output=True, text=True, timeout=300
    )


def test_run_writes_log_and_recording_and_prints_summary(
    two_rooms_path: Path, tmp_path: Path
) -> None:
    out = tmp_path / "r"
    result = runner.invoke(
        app,
        [
            "run",
            "--env",
            str(two_rooms_path),
            "--method",
            "I_v",
            "--seed",
            "0",
            "--out",
            str(out),
            "--no-progress",
        ],
    )
    assert result.exit_code == 0, result.output
    for key in (
        "status",
        "exploration time",
        "coverage",
        "decision steps",
        "path length",
        "wall time",
    ):
        assert key in result.output
    assert "finished" in result.output
    # the observable coverage the rollout computed at the end, as the log's summary has it
    line = next(x for x in result.output.splitlines() if x.startswith("coverage (obs.)"))
    from recorder import read_log

    summary = read_log(out / "run.mcap").summary
    assert summary is not None and summary.coverage_observable is not None
    assert float(line.split()[2]) == round(summary.coverage_observable, 4) > 0.99
    assert (out / "run.mcap").is_file() and (out / "run.rrd").is_file()
    assert not list(out.glob("*.partial"))


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--method", "I_q"], "unknown method"),
        (["--max-range-m", "0"], "max_range_m"),
        (["--resolution-m", "-0.1"], "resolution_m"),
    ],
)
def test_bad_values_exit_2_with_one_line(
    two_rooms_path: Path, tmp_path: Path, args, needle
) -> None:
    out = tmp_path / "r"
    proc = _explog("run", "--env", str(two_rooms_path), "--out", str(out), "--no-progress", *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    "text",
    ["not json", json.dumps({"verts": [[0, 0], [1, 0]]}), json.dumps({"verts": []})],
)
def test_malformed_plan_exit_2(tmp_path: Path, text: str) -> None:
    plan = tmp_path / "bad.json"
    plan.write_text(text)
    out = tmp_path / "r"
    proc = _explog("run", "--env", str(plan), "--out", str(out), "--no-progress")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_plan_without_free_space_exit_2(tmp_path: Path) -> None:
    # A 0.3 m x 0.3 m room: free cells exist but none with room for the robot.
    plan = tmp_path / "tiny.json"
    plan.write_text(
        json.dumps(
            {
                "verts": [[0, 0], [0.3, 0], [0.3, 0.3], [0, 0.3]],
                "id": "tiny",
                "room_category": {},
                "room_num": 1,
                "bbox": {"min": [0, 0], "max": [0.3, 0.3]},
            }
        )
    )
    proc = _explog("run", "--env", str(plan), "--out", str(tmp_path / "r"), "--no-progress")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r" / "run.mcap").exists()


def test_existing_run_is_not_overwritten(two_rooms_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "r"
    args = ["run", "--env", str(two_rooms_path), "--out", str(out), "--no-progress", "--no-rrd"]
    assert runner.invoke(app, args).exit_code == 0
    before = (out / "run.mcap").read_bytes()
    proc = _explog(*args[1:] if args[0] != "run" else args)
    assert proc.returncode == 2 and "already" in proc.stderr
    assert (out / "run.mcap").read_bytes() == before


def test_sweep_skips_finished_runs(two_rooms_path: Path, tmp_path: Path) -> None:
    jobs = sweep_jobs([two_rooms_path], ["I_n", "I_v"], [0], tmp_path, score_all=False)
    assert len(run_sweep(jobs, workers=1).ran) == 2
    assert all(is_done(j) for j in jobs)
    again = run_sweep(jobs, workers=1)
    assert again.ran == [] and len(again.already_done) == 2
    result = runner.invoke(app, ["table", str(tmp_path)])
    assert result.exit_code == 0 and "| two_rooms |" in result.output
    (jobs[0].out_dir / "run.mcap").write_bytes(b"changed")
    assert not is_done(jobs[0])
    result = runner.invoke(app, ["table", str(tmp_path)])  # an unreadable log: skipped, named
    assert result.exit_code == 0 and "| two_rooms |" in result.output
    assert f"skipped {jobs[0].out_dir / 'run.mcap'}" in result.output


def test_parse_seeds() -> None:
    assert parse_seeds("0-2") == [0, 1, 2]
    assert parse_seeds("1,4") == [1, 4]
    with pytest.raises(InputError):
        parse_seeds("a-b")


def test_sigint_during_a_real_run_leaves_an_interrupted_log(tmp_path: Path) -> None:
    import signal
    import time

    env = Path(__file__).parents[1] / "datasets" / "environments" / "env3.json"
    out = tmp_path / "r"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "explog",
            "run",
            "--env",
            str(env),
            "--method",
            "I_v",
            "--out",
            str(out),
            "--no-progress",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    from explorer.errors import InputError
    from recorder import read_log

    deadline = time.time() + 120
    steps = 0
    while steps < 1 and time.time() < deadline:  # some steps into the run
        time.sleep(0.1)
        try:
            steps = len(read_log(out / "run.mcap.partial").steps)
        except (InputError, FileNotFoundError):
            pass
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[:3000]
    log = read_log(out / "run.mcap")
    assert log.status == "interrupted" and not log.truncated
    assert len(log.steps) >= 1 and log.summary is not None
    assert not list(out.glob("*.partial"))


def test_same_seed_gives_the_same_messages_on_every_channel_but_timing(
    two_rooms_path: Path, tmp_path: Path
) -> None:
    from explog.service import build_config, run_experiment
    from recorder import topics
    from tests.test_recorder_integrity import _digests

    config = build_config(two_rooms_path, "I_m", 3)
    a = run_experiment(config, tmp_path / "a", rrd=False)
    b = run_experiment(config, tmp_path / "b", rrd=False, background=False)
    da, db = _digests(a.mcap_path), _digests(b.mcap_path)
    assert set(da) == set(db) and len(da) >= 9
    for topic in da:
        if topic in topics.NONDETERMINISTIC:
            assert da[topic] != db[topic]
        else:
            assert da[topic] == db[topic], topic
    c = run_experiment(build_config(two_rooms_path, "I_m", 4), tmp_path / "c", rrd=False)
    assert _digests(c.mcap_path)["/robot/pose"] != da["/robot/pose"]
