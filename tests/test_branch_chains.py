"""Branches compose (docs/method.md section 9.6): a branch of a branch of a branch is a log
that every reader takes, whose decisions follow the chain.

A seeded loop draws 4 chains of depth 3 on tests/data/two_rooms.json (I_m, seed 0, state
snapshots): at each level a decision, a mode, a method or none (the parent's own, decision
by decision) and a replicate or none. Each branch is checked against a model of the chain
written here (which metric decides each step) and read by ``explog info`` and ``verify``;
a level that changes nothing is its parent, message for message; the last of each chain is
also replayed, reproduced bit for bit from its provenance alone, loaded by analysis.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from explog import service
from explog.branch import run_branch
from explog.cli import app
from recorder import read_log
from recorder.compare import first_difference

DATA = Path(__file__).parent / "data"
METHODS = ("I_m", "I_n", "I_v")

Schedule = Callable[[int], str]


@pytest.fixture(scope="module")
def rooms(tmp_path_factory: pytest.TempPathFactory) -> Path:
    config = service.build_config(DATA / "two_rooms.json", "I_m", 0)
    out = tmp_path_factory.mktemp("rooms") / "parent"
    return service.run_experiment(config, out, rrd=False, background=False).mcap_path


def _then(schedule: Schedule, k: int, mode: str, method: str | None) -> Schedule:
    """The model: the parent's method at every step but those the branch decides."""

    def at(s: int) -> str:
        decides = s == k or (mode == "takeover" and s > k)
        return (method or schedule(s)) if decides else schedule(s)

    return at


def _decided_by(path: Path) -> list[set[str]]:
    return [set(st.viewpoints.values) for st in read_log(path).steps if st.viewpoints.count]


def test_four_random_depth_3_chains_are_logs_every_reader_takes(
    rooms: Path, tmp_path: Path
) -> None:
    from analysis.loading import load_frames
    from explog.reproduce import reproduce_log

    rng = np.random.default_rng(33)
    runner = CliRunner()
    for c in range(4):
        path: Path = rooms
        schedule: Schedule = lambda s: "I_m"  # noqa: E731
        for level in range(3):
            n = len(read_log(path).steps)
            k = int(rng.integers(0, n))
            mode = str(rng.choice(["takeover", "swap"]))
            method = [None, *METHODS][int(rng.integers(0, 1 + len(METHODS)))]
            replicate = None if rng.random() < 0.6 else int(rng.integers(0, 2))
            what = f"chain {c} level {level}: k {k} {mode} {method} r{replicate}"
            result = run_branch(
                path,
                at_step=k,
                out_dir=tmp_path / f"c{c}" / f"l{level}",
                method=method,
                mode=mode,  # type: ignore[arg-type]
                replicate=replicate,
                rrd=False,
            )
            assert result.exact, what
            schedule = _then(schedule, k, mode, method)
            got = _decided_by(result.mcap_path)
            steps = [st for st in read_log(result.mcap_path).steps if st.viewpoints.count]
            assert got == [{schedule(st.step)} for st in steps], what
            if method is None and replicate is None:
                found, _ = first_difference(path, result.mcap_path)
                assert found is None, f"{what}: {found.describe()}"  # it is its parent
            info = runner.invoke(app, ["info", str(result.mcap_path)])
            assert info.exit_code == 0, f"{what}: {info.output}"
            assert f"branched at       decision {k} ({mode})" in info.output, what
            verify = runner.invoke(app, ["verify", str(result.mcap_path)])
            assert verify.exit_code == 0 and verify.output.startswith("ok "), verify.output
            path = result.mcap_path
        rrd = tmp_path / f"c{c}.rrd"
        replay = runner.invoke(app, ["replay", str(path), "--rrd", str(rrd)])
        assert replay.exit_code == 0 and rrd.stat().st_size > 0, replay.output
        again = reproduce_log(path)
        assert again.ok and again.mode == "exact", again.describe()
        frames = load_frames(path, kinds=("runs", "steps"), cache_dir=tmp_path / "cache")
        assert frames.steps.height == len(read_log(path).steps)


REFERENCE_LOGS = Path(__file__).parent.parent / "datasets" / "reference_logs"


def _branch_reference_log(name: str, tmp_path: Path) -> None:
    """The committed log, of another source tree than any checkout's: its prefix is
    re-simulated, compared message by message, and the branch is exact and says so."""
    path = REFERENCE_LOGS / name
    log = read_log(path)
    n = len(log.steps)
    for k in sorted({0, n // 2, n - 1}):
        result = run_branch(
            path,
            at_step=k,
            out_dir=tmp_path / f"k{k}",
            score_all=bool(log.start.config["score_all"]),
            rrd=False,
            log=log,
        )
        assert result.exact and result.checked_elsewhere, f"{name} at {k}"
        provenance = read_log(result.mcap_path).start.provenance
        assert provenance["branch.exact"].startswith(
            "exact: prefix re-simulated and checked under another source version"
        )
        found, _ = first_difference(path, result.mcap_path)
        assert found is None, f"{name} at {k}: {found.describe()}"  # nothing changed: the log


def test_the_reference_log_without_the_network_branches_at_first_middle_last(
    tmp_path: Path,
) -> None:
    _branch_reference_log("env1_I_m_s0.mcap", tmp_path)


@pytest.mark.branch_slow
def test_the_reference_log_of_the_network_branches_at_first_middle_last(tmp_path: Path) -> None:
    _branch_reference_log("two_rooms_PI_m_s0_all.mcap", tmp_path)
