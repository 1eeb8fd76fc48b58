"""SIGINT / SIGTERM during a run: both files are closed, renamed, and say interrupted."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from explog.signals import Interrupted, stop_on_signals
from recorder import read_log

ROOT = Path(__file__).resolve().parents[1]
RERUN = str(Path(sys.executable).parent / "rerun")

# A slow synthetic run: it says "ready" after two steps, then keeps writing until signalled.
CHILD = """
import signal, sys, time
from pathlib import Path
from explog.signals import stop_on_signals
from explorer.records import StepRecord
from recorder import RunWriter
from tests.recorder_fixtures import make_run

out, rrd = Path(sys.argv[1]), sys.argv[2] == "rrd"
records = make_run(0, n_steps=400, scans_per_step=2, prediction=False)
with stop_on_signals() as stop:
    writer = RunWriter(out, rrd=rrd)
    try:
        for record in records:
            if stop():  # the rollout polls the same flag at every tick
                break
            writer.write(record)
            if isinstance(record, StepRecord):
                if record.step == 1:
                    print("ready", flush=True)
                time.sleep(0.02)
    finally:
        stop.hard_stop = False
        writer.close()
print(f"stopped by {signal.Signals(stop.signum).name}", flush=True)
sys.exit(130)
"""


@pytest.mark.parametrize(("signum", "rrd"), [(signal.SIGINT, False), (signal.SIGTERM, True)])
def test_signal_leaves_a_valid_interrupted_log(tmp_path: Path, signum: int, rrd: bool) -> None:
    out = tmp_path / "run"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out), "rrd" if rrd else "mcap"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        child.send_signal(signum)
        stdout, stderr = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 130, stderr
    assert signal.Signals(signum).name in stdout
    assert not list(out.glob("*.partial"))
    log = read_log(out / "run.mcap")
    assert log.status == "interrupted" and not log.truncated
    assert 2 <= len(log.steps) < 400
    assert log.summary is not None and log.summary.decision_steps == len(log.steps)
    if rrd:
        verify = subprocess.run(
            [RERUN, "rrd", "verify", str(out / "run.rrd")], capture_output=True, timeout=120
        )
        assert verify.returncode == 0, verify.stderr


def test_first_signal_sets_the_flag_second_raises_and_handlers_come_back() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        assert not stop()
        os.kill(os.getpid(), signal.SIGTERM)  # the handler runs before the next bytecode
        assert stop() and stop.signum == signal.SIGTERM
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGINT)
        stop.hard_stop = False
        os.kill(os.getpid(), signal.SIGINT)  # ignored while the cleanup runs
    assert signal.getsignal(signal.SIGTERM) is before
