"""Issue 26 cases 2-3: a sweep stopped by SIGINT/SIGTERM (to the driver or its process group)
stops promptly, closes the running runs' logs as interrupted, marks none of them done, exits
130/143 with one line; a rerun runs each interrupted run exactly once. A SIGKILLed driver's
workers end too. Real signals, real processes; a tiny plan."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from explog.sweep import DONE, RUNNING, job_state, sweep_jobs
from recorder import read_log

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "datasets" / "environments" / "env1.json"  # I_n runs of some seconds


def _sweep_args(
    out: Path, seeds: str, *, executor: str = "local", grid: tuple[str, ...] = ()
) -> list[str]:
    return [
        sys.executable,
        "-m",
        "explog",
        "sweep",
        str(PLAN),
        "--methods",
        "I_n",
        "--seeds",
        seeds,
        "--grid",
        "planner.time_cap_s=1000",
        *(a for g in grid for a in ("--grid", g)),
        "--executor",
        executor,
        "--workers",
        "1",
        "--out",
        str(out),
    ]


def _wait_for(predicate, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return False


def _started(out: Path) -> bool:
    """A run is under way once its log holds a step (the first chunk is flushed)."""
    from tests.reliability.hardening import _under_way

    return _under_way(out)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _workers(out: Path) -> list[int]:
    pids = []
    for running in out.rglob(RUNNING):
        try:
            pids.append(int(json.loads(running.read_text())["pid"]))
        except (OSError, ValueError, KeyError):
            pass
    return pids


@pytest.mark.parametrize(
    ("signum", "group", "code"),
    [(signal.SIGTERM, False, 143), (signal.SIGINT, True, 130)],
    ids=["SIGTERM-driver", "SIGINT-group"],
)
def test_a_signalled_sweep_stops_at_once_and_resumes_exactly(
    tmp_path: Path, signum: int, group: bool, code: int
) -> None:
    out = tmp_path / "sweep"
    args = _sweep_args(out, "0-2")
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        start_new_session=True,
    )
    try:
        assert _wait_for(lambda: _started(out), 240), "no run started"
        t0 = time.monotonic()
        if group:
            os.killpg(proc.pid, signum)
        else:
            os.kill(proc.pid, signum)
        _stdout, stderr = proc.communicate(timeout=90)
        stop_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == code, stderr
    lines = stderr.strip().splitlines()
    assert lines[-1] == f"explog: interrupted by {signal.Signals(signum).name}"
    assert all(line.startswith("[") for line in lines[:-1])  # progress of runs that ended
    assert stop_s < 60
    assert not list(out.rglob("*.partial"))
    done = len(lines) - 1
    statuses = sorted(read_log(p).status for p in out.rglob("run.mcap"))
    assert statuses == ["finished"] * done + ["interrupted"]  # the queue did not go on
    assert len(list(out.rglob(DONE))) == done
    grid = [("planner.time_cap_s", [("1000", 1000.0)])]
    jobs = sweep_jobs([PLAN], ["I_n"], [0, 1, 2], out, grid=grid)
    states = [job_state(j)[0] for j in jobs]
    assert states.count("todo") == 3 - done


def test_an_interrupted_marker_is_not_done(tmp_path: Path) -> None:
    # Sweeps before issue 26 wrote DONE.json for a run stopped by a signal.
    from explog.service import expected_provenance
    from explorer.io import sha256_file

    (job,) = sweep_jobs([PLAN], ["I_n"], [0], tmp_path)
    job.out_dir.mkdir(parents=True)
    (job.out_dir / "run.mcap").write_bytes(b"x")
    marker = {
        **expected_provenance(job.config),
        "mcap_sha256": sha256_file(job.out_dir / "run.mcap"),
        "status": "interrupted",
    }
    (job.out_dir / DONE).write_text(json.dumps(marker))
    assert job_state(job) == ("todo", "the run ended interrupted")
    (job.out_dir / DONE).write_text(json.dumps({**marker, "status": "finished"}))
    assert job_state(job)[0] == "done"


def test_workers_end_when_the_driver_is_killed(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    # A 10 ms scan period (ten times as many scans as the default): every run
    # takes long enough that the driver is killed while one is in flight.
    proc = subprocess.Popen(
        _sweep_args(out, "0-2", grid=("sensor.scan_period_s=0.01",)),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=tmp_path,
        start_new_session=True,
    )
    try:
        assert _wait_for(lambda: _started(out), 240), "no run started"
        workers = _workers(out)
        assert workers
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        assert _wait_for(lambda: not any(_alive(p) for p in workers), 60), "workers outlived"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    # The run in flight was closed as interrupted and not marked done (any run finished
    # before the kill is marked done and finished).
    logs = list(out.rglob("run.mcap"))
    open_runs = [log for log in logs if not (log.parent / DONE).exists()]
    assert len(open_runs) == 1, logs
    assert read_log(open_runs[0]).status == "interrupted"
    for log in logs:
        if log not in open_runs:
            assert read_log(log).status == "finished"
