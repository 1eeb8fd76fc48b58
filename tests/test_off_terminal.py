"""Off a terminal (a log file, CI): no carriage-return redraws, no escape codes, no banners,
and files created with the process umask."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.tables import write_atomic
from explorer.progress import progress_bar

DATA = Path(__file__).parent / "data"


def test_run_writes_plain_lines_to_a_pipe(tmp_path: Path) -> None:
    explog = Path(sys.executable).parent / "explog"
    cmd = [str(explog), "run", "--env", str(DATA / "two_rooms.json"), "--method", "I_m"]
    env = {k: v for k, v in os.environ.items() if k not in ("NO_COLOR", "RUST_LOG_STYLE")}
    done = subprocess.run(
        [*cmd, "--out", str(tmp_path / "run")],  # with the .rrd: Rerun runs in the process
        capture_output=True,  # pipes: not a terminal
        text=True,
        timeout=300,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    for text in (done.stdout, done.stderr):
        assert "\r" not in text and "\x1b[" not in text and "Welcome to Rerun" not in text
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("I_m: step ") and ", coverage " in last and "s cap)" in last


def test_analysis_progress_is_plain_lines_off_a_terminal() -> None:
    out = io.StringIO()
    bar = progress_bar(3, desc="loading logs", unit="log", stream=out, every_s=0.0)
    for _ in range(3):
        bar.update(1)
    bar.close()
    text = out.getvalue()
    assert "\r" not in text and "\x1b" not in text
    assert text.splitlines()[-1] == "loading logs: 3/3 log"


@pytest.mark.parametrize("umask", [0o022, 0o002])
def test_report_files_get_the_umask_mode(tmp_path: Path, umask: int) -> None:
    old = os.umask(umask)
    try:
        path = write_atomic(tmp_path / "table.md", "x\n")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_dataset_build_progress_is_plain_lines_off_a_terminal() -> None:
    """The bar of dataset builds, training and evaluation is the same helper: a postfix and a
    start offset come out as plain lines, with no carriage return."""
    out = io.StringIO()
    bar = progress_bar(4, desc="plans", unit="plan", stream=out, every_s=0.0, initial=1)
    bar.set_postfix(samples=10)
    bar.update(1)
    bar.close()
    text = out.getvalue()
    assert "\r" not in text and "\x1b" not in text
    assert text.splitlines()[-1] == "plans: 2/4 plan (samples=10)"
    silent = io.StringIO()
    quiet = progress_bar(4, desc="plans", unit="plan", stream=silent, enabled=False)
    quiet.update(1)
    quiet.close()
    assert silent.getvalue() == ""
