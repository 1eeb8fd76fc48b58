"""The CLI behaves like the tools beside it: root options after the subcommand, completion of
every option (the generated configuration flags too), a closed pipe ends quietly, progress off
a terminal prints each state once."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

from explog.app import hoist_global_flags
from explog.progress import RunProgress
from tests.recorder_fixtures import make_run

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "datasets" / "reference_logs" / "env1_I_m_s0.mcap"


EXPLOG = Path(sys.executable).parent / "explog"  # the console script (completion needs its name)


def _explog(*args: str, env: dict[str, str] | None = None, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(EXPLOG), *args],
        env={**os.environ, **(env or {})},
        text=True,
        **kw,  # type: ignore[call-overload]
    )


def test_root_flags_are_hoisted_from_after_the_subcommand() -> None:
    names = {"info", "run", "envs"}
    assert hoist_global_flags(["info", "-v", "L"], names) == ["-v", "info", "L"]
    assert hoist_global_flags(["-q", "info", "L"], names) == ["-q", "info", "L"]
    assert hoist_global_flags(["envs", "import", "x", "--quiet"], names) == [
        "--quiet",
        "envs",
        "import",
        "x",
    ]
    assert hoist_global_flags(["run", "--", "-v"], names) == ["run", "--", "-v"]
    assert hoist_global_flags(["--version"], names) == ["--version"]


def test_verbose_after_the_subcommand_works() -> None:
    p = _explog("info", str(LOG), "-v", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert "explog: took" in err
    assert str(LOG.name) in out


def _complete(words: str) -> list[str]:
    cword = str(len(words.split()) - 1)
    env = {"_EXPLOG_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": cword}
    p = _explog(env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, _ = p.communicate(timeout=120)
    return out.split()


def test_completion_offers_run_and_branch_configuration_flags() -> None:
    run = _complete("explog run --planner.dis")
    assert "--planner.distance-weight-per-m" in run
    assert "--out" in _complete("explog run --ou")
    branch = _complete("explog branch --sensor.max")
    assert "--sensor.max-range-m" in branch
    assert "--at-step" in _complete("explog branch --at")  # its own options as before


def test_a_closed_pipe_ends_quietly() -> None:
    p = _explog("info", str(LOG), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()  # the reader went away before the first line
    err = p.stderr.read()
    p.wait(timeout=120)
    assert p.returncode in (0, 141)
    assert err == ""


def test_redirected_progress_never_repeats_a_line() -> None:
    out = io.StringIO()
    t = [0.0]
    bar = RunProgress("I_m", 100.0, stream=out, terminal=False, every_s=0.0, clock=lambda: t[0])
    for record in make_run(1, n_steps=3, scans_per_step=2):
        t[0] += 1.0
        bar.update(record)
    bar.close()  # the summary's state was already printed: not again
    lines = out.getvalue().splitlines()
    assert len(lines) == len(set(lines))
    assert lines[-1].count("step 3") == 1
