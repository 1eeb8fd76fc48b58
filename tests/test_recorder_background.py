"""BackgroundRunWriter: the same log as the inline writer, and a log even if the parent dies."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from explorer.errors import InputError
from recorder import BackgroundRunWriter, read_log, topics
from tests.recorder_fixtures import assert_steps_equal, make_run
from tests.test_recorder_integrity import _digests, _write


def test_background_log_equals_inline_log(tmp_path: Path) -> None:
    records = make_run(3, timing_seed=1)
    inline = _digests(_write(tmp_path / "inline", records))
    writer = BackgroundRunWriter(tmp_path / "bg", rrd=True)
    for record in records:
        writer.write(record)
    writer.close()
    assert (tmp_path / "bg" / "run.rrd").is_file()
    assert not list((tmp_path / "bg").glob("*.partial"))
    background = _digests(tmp_path / "bg" / "run.mcap")
    assert set(background) == set(inline)
    for topic in set(topics.SCHEMAS) - set(topics.NONDETERMINISTIC):
        assert background[topic] == inline[topic], topic
    log = read_log(tmp_path / "bg" / "run.mcap")
    steps = [r for r in records if type(r).__name__ == "StepRecord"]
    for a, b in zip(log.steps, steps, strict=True):
        assert_steps_equal(a, b)


def test_existing_run_is_refused_in_the_caller(tmp_path: Path) -> None:
    _write(tmp_path, make_run(1))
    with pytest.raises(InputError, match="already exists"):
        BackgroundRunWriter(tmp_path, rrd=False)


def test_parent_killed_leaves_a_closed_interrupted_log(tmp_path: Path) -> None:
    script = textwrap.dedent(
        f"""
        import os, signal
        from recorder import BackgroundRunWriter
        from tests.recorder_fixtures import make_run
        records = make_run(5)
        w = BackgroundRunWriter({str(tmp_path)!r}, rrd=False)
        w.wait_ready()
        for r in records[:-3]:  # stop before the summary
            w.write(r)
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], cwd=Path(__file__).parents[1])
    assert proc.returncode == -9
    log_path = tmp_path / "run.mcap"
    for _ in range(100):  # the child closes the log on end-of-file, shortly after
        if log_path.exists():
            break
        time.sleep(0.05)
    log = read_log(log_path)
    assert log.status == "interrupted" and not log.truncated and len(log.steps) >= 1
