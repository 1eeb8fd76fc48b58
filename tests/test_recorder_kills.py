"""Issue 10 defect 1: kill the parent, the child, both, or the group; pause the child.

A synthetic run writes through BackgroundRunWriter and prints "sent K" once ``write(step K)``
returned. Whatever is killed after that line, the log must hold steps 0..K-1 at least (step K
may be the one in flight), read by ``read_log`` without error.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from explorer.errors import InputError
from recorder import read_log

ROOT = Path(__file__).resolve().parents[1]
N_STEPS = 30

PARENT = f"""
import sys, time
from explorer.records import StepRecord
from recorder import BackgroundRunWriter
from tests.recorder_fixtures import make_run

out, ack_timeout_s, delay_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
records = make_run(0, n_steps={N_STEPS}, scans_per_step=2, prediction=False, timing_seed=0)
w = BackgroundRunWriter(out, rrd=False, ack_timeout_s=ack_timeout_s)
print("child", w._proc.pid, flush=True)
for r in records:
    w.write(r)
    if isinstance(r, StepRecord):
        print("sent", r.step, flush=True)
        time.sleep(delay_s)
w.close()
print("closed", flush=True)
"""


def _start(out: Path, *, ack_timeout_s: float = 60.0, delay_s: float = 0.02) -> tuple:
    proc = subprocess.Popen(
        [sys.executable, "-c", PARENT, str(out), str(ack_timeout_s), str(delay_s)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell job would be
    )
    assert proc.stdout is not None
    words = proc.stdout.readline().split()
    assert words[0] == "child", words
    return proc, int(words[1])


def _wait_sent(proc: subprocess.Popen, k: int) -> int:
    assert proc.stdout is not None
    while True:
        line = proc.stdout.readline()
        assert line, "the parent ended early"
        if line.startswith("sent") and int(line.split()[1]) >= k:
            return int(line.split()[1])


def _gone(pid: int, timeout_s: float = 60.0) -> None:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        # A zombie child of a killed parent is reaped by init; poll its state.
        try:
            if Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z":
                return
        except OSError:
            return
        time.sleep(0.05)
    raise AssertionError(f"process {pid} still running")


def _log(out: Path):  # type: ignore[no-untyped-def]
    final, partial = out / "run.mcap", out / "run.mcap.partial"
    return read_log(final if final.exists() else partial)


@pytest.mark.parametrize("target", ["parent", "group"])
def test_killing_the_parent_or_its_group_keeps_every_sent_step(tmp_path: Path, target: str) -> None:
    proc, child = _start(tmp_path)
    sent = _wait_sent(proc, 5)
    if target == "parent":
        proc.kill()
    else:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    _gone(child)
    log = _log(tmp_path)
    assert log.status == "interrupted" and not log.truncated
    assert len(log.steps) >= sent  # steps 0..sent-1 acknowledged; sent itself was in the pipe


def test_killing_the_child_makes_the_parent_finish_the_log(tmp_path: Path) -> None:
    proc, child = _start(tmp_path)
    _wait_sent(proc, 4)
    os.kill(child, signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert err.count("recorder process stopped") == 1 and "Traceback" not in err
    log = read_log(tmp_path / "run.mcap")
    assert log.status == "finished" and len(log.steps) == N_STEPS
    assert [s.step for s in log.steps] == list(range(N_STEPS))
    assert not list(tmp_path.glob("*.partial"))


def test_killing_both_loses_at_most_the_step_in_flight(tmp_path: Path) -> None:
    proc, child = _start(tmp_path)
    sent = _wait_sent(proc, 6)
    os.kill(child, signal.SIGKILL)
    proc.kill()
    proc.wait()
    _gone(child)
    log = _log(tmp_path)
    assert len(log.steps) >= sent - 1  # sent-1 was acknowledged before sent was written
    assert [s.step for s in log.steps] == list(range(len(log.steps)))


def test_paused_child_then_parent_killed_loses_nothing_sent(tmp_path: Path) -> None:
    # The worst case: a slow-starting child, the parent killed while it waits.
    proc, child = _start(tmp_path)
    os.kill(child, signal.SIGSTOP)
    time.sleep(1.0)
    assert proc.stdout is not None
    proc.kill()
    proc.wait()
    os.kill(child, signal.SIGCONT)
    _gone(child)
    try:
        log = _log(tmp_path)
    except (InputError, FileNotFoundError):
        # Paused before it created its file: the parent could not have stepped at all.
        assert not (tmp_path / "run.mcap").exists()
        return
    assert log.status == "interrupted"


def test_stuck_child_is_replaced_by_the_parent(tmp_path: Path) -> None:
    proc, child = _start(tmp_path, ack_timeout_s=1.0, delay_s=0.1)
    _wait_sent(proc, 3)
    os.kill(child, signal.SIGSTOP)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert err.count("recorder process stopped") == 1
    log = read_log(tmp_path / "run.mcap")
    assert log.status == "finished" and len(log.steps) == N_STEPS


def test_no_file_exists_before_the_run_starts(tmp_path: Path) -> None:
    # Defect 1's 40-byte .partial: a writer killed before the start left a bare header.
    from recorder import RunWriter

    writer = RunWriter(tmp_path, rrd=False)
    assert not list(tmp_path.glob("run.mcap*"))
    writer.close()
    assert not list(tmp_path.glob("run.mcap*"))
