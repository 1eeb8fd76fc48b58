"""``explog branch``: the state at decision K is the parent's, bit for bit (issue 23).

The contract: a branch with the parent's method and settings reproduces the parent's log, every
message on every channel but ``/explog/timing``, at every decision K; a branch with another
method leaves the steps before K untouched and decides K with that method.

The parents are written here: closets.json with ``planner.max_goal_attempts = 1`` (I_m, seed 0:
14 decisions whose goals end ``stuck`` and ``given_up``, the run stalls with ``given_up``) and
two_rooms.json with PI_m (3 decisions, the network), both written with state snapshots (the
default), and the closets run once more without them. The default suite branches the closets run
at every decision from its snapshots and by re-simulation (the log without them), and the PI_m
run at every decision from its snapshots; ``-m branch_slow`` also re-simulates the PI_m run at
every decision.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from explog import service
from explog.branch import prefix_difference, run_branch
from explorer.errors import InputError
from explorer.records import GoalEnd
from recorder import read_log
from recorder.compare import first_difference

DATA = Path(__file__).parent / "data"


def _parent(tmp: Path, env: str, method: str, snapshots: bool = True, **values: object) -> Path:
    config = service.build_config(DATA / env, method, 0, **values)
    result = service.run_experiment(
        config, tmp / "parent", rrd=False, background=False, snapshots=snapshots
    )
    return result.mcap_path


@pytest.fixture(scope="module")
def closets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _parent(
        tmp_path_factory.mktemp("closets"),
        "closets.json",
        "I_m",
        planner__max_goal_attempts=1,
    )


@pytest.fixture(scope="module")
def closets_replay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The closets run written without snapshots (as logs before them were)."""
    return _parent(
        tmp_path_factory.mktemp("closets_replay"),
        "closets.json",
        "I_m",
        snapshots=False,
        planner__max_goal_attempts=1,
    )


@pytest.fixture(scope="module")
def rooms_pi(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _parent(tmp_path_factory.mktemp("rooms_pi"), "two_rooms.json", "PI_m")


def _same_at_every_step(
    parent: Path, tmp: Path, steps: list[int] | None = None, *, use_snapshot: bool = True
) -> int:
    log = read_log(parent)
    ks = list(range(len(log.steps))) if steps is None else steps
    score_all = bool(log.start.config["score_all"])
    snapshots = log.steps[0].snapshot is not None
    for k in ks:
        out = tmp / f"k{k}"
        result = run_branch(
            parent,
            at_step=k,
            out_dir=out,
            score_all=score_all,
            rrd=False,
            log=log,
            use_snapshot=use_snapshot,
        )
        assert result.exact and result.changed == "nothing"
        # Restored from decision K's own snapshot, or re-simulated from the start.
        assert result.restored_at == (k if snapshots and use_snapshot else None)
        found, count = first_difference(parent, result.mcap_path)
        assert found is None, f"branch at {k}: {found.describe()}"
        assert count > 0
        branched = read_log(result.mcap_path)
        assert branched.start.config == log.start.config
        assert branched.start.provenance["branch.at_step"] == str(k)
    return len(ks)


def test_closets_parent_has_stuck_and_given_up_ends(closets: Path) -> None:
    log = read_log(closets)
    ends = {st.previous_goal_end for st in log.steps}
    assert {GoalEnd.STUCK, GoalEnd.GIVEN_UP} <= ends
    assert len(log.steps) == 14
    assert log.summary is not None and str(log.summary.termination) == "given_up"


def test_branch_with_the_same_settings_is_the_parent_at_every_step(
    closets: Path, tmp_path: Path
) -> None:
    """From the snapshot of every decision (stuck and given_up ends among them)."""
    assert all(st.snapshot is not None for st in read_log(closets).steps)
    assert _same_at_every_step(closets, tmp_path) == 14


def test_branch_of_a_log_without_snapshots_replays_the_prefix(
    closets_replay: Path, tmp_path: Path
) -> None:
    """A log without snapshots (older logs, --no-snapshots) branches by re-simulation."""
    log = read_log(closets_replay)
    assert all(st.snapshot is None for st in log.steps)
    assert "/explog/snapshot" not in log.channels
    assert _same_at_every_step(closets_replay, tmp_path) == 14


def test_snapshots_change_no_other_message(closets: Path, closets_replay: Path) -> None:
    from recorder import topics
    from recorder.compare import first_difference

    found, count = first_difference(
        closets_replay, closets, skip=frozenset({topics.TIMING, topics.SNAPSHOT})
    )
    assert found is None and count > 0


def test_branch_of_a_network_run_is_the_parent(rooms_pi: Path, tmp_path: Path) -> None:
    """PI_m from the snapshot of every decision."""
    assert _same_at_every_step(rooms_pi, tmp_path) == len(read_log(rooms_pi).steps)


def test_branch_of_a_network_run_by_replay(rooms_pi: Path, tmp_path: Path) -> None:
    assert _same_at_every_step(rooms_pi, tmp_path, steps=[1], use_snapshot=False) == 1


@pytest.mark.branch_slow
def test_branch_of_a_network_run_at_every_step_by_replay(rooms_pi: Path, tmp_path: Path) -> None:
    n = len(read_log(rooms_pi).steps)
    assert _same_at_every_step(rooms_pi, tmp_path, use_snapshot=False) == n


def _another_method(closets: Path, tmp_path: Path, steps: list[int] | None) -> int:
    log = read_log(closets)
    differed = 0
    # The last decision has no goal.
    for k in range(len(log.steps) - 1) if steps is None else steps:
        out = tmp_path / f"k{k}"
        result = run_branch(closets, at_step=k, out_dir=out, method="I_v", rrd=False, log=log)
        assert "method: I_m -> I_v" in result.changed
        assert prefix_difference(closets, result.mcap_path, k) is None
        new = read_log(result.mcap_path)
        assert new.start.method == "I_v"
        for a, b in zip(log.steps[:k], new.steps[:k], strict=True):
            assert a.goal == b.goal and np.array_equal(a.log_odds, b.log_odds)
        p, b = log.steps[k], new.steps[k]
        # Same state at K: same map, pose, frontiers and candidates ...
        assert p.pose == b.pose and np.array_equal(p.observed, b.observed)
        assert np.array_equal(p.frontiers.cells_ij, b.frontiers.cells_ij)
        assert np.array_equal(p.viewpoints.xy_m, b.viewpoints.xy_m)
        # ... and the goal is I_v's choice among them.
        assert b.goal is not None and p.goal is not None
        assert set(b.viewpoints.values) == {"I_v"}
        assert b.goal.information == b.viewpoints.values["I_v"][b.goal.viewpoint_index]
        if b.goal.viewpoint_index != p.goal.viewpoint_index:
            differed += 1
    return differed


def test_another_method_keeps_the_prefix_and_decides_k_with_it(
    closets: Path, tmp_path: Path
) -> None:
    assert _another_method(closets, tmp_path, [0, 4, 9]) >= 1


@pytest.mark.branch_slow
def test_another_method_at_every_step(closets: Path, tmp_path: Path) -> None:
    assert _another_method(closets, tmp_path, None) >= 1


def test_swap_decides_one_step_with_the_other_metric(closets: Path, tmp_path: Path) -> None:
    log = read_log(closets)
    result = run_branch(
        closets,
        at_step=1,
        out_dir=tmp_path / "swap",
        method="I_v",
        mode="swap",
        rrd=False,
        log=log,
    )
    new = read_log(result.mcap_path)
    assert new.start.method == "I_m"  # the run's own method, but at one decision
    assert new.start.provenance["branch.mode"] == "swap"
    for st in new.steps[2:]:
        if st.goal is not None:
            assert st.goal.information == st.viewpoints.values["I_m"][st.goal.viewpoint_index]
    assert set(new.steps[1].viewpoints.values) == {"I_v"}


def test_replicates_reseed_after_k(closets: Path, tmp_path: Path) -> None:
    log = read_log(closets)
    paths = [
        run_branch(
            closets,
            at_step=3,
            out_dir=tmp_path / f"r{r}",
            replicate=r,
            rrd=False,
            log=log,
        )
        for r in range(2)
    ]
    for p in paths:
        assert prefix_difference(closets, p.mcap_path, 3) is None
        assert read_log(p.mcap_path).start.provenance["branch.replicate"] in ("0", "1")
    assert first_difference(paths[0].mcap_path, paths[1].mcap_path)[0] is not None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"at_step": 99}, "beyond the log's decisions"),
        ({"at_step": 1, "values": {"robot.radius_m": 0.3}}, "cannot be changed in a branch"),
        ({"at_step": 1, "values": {"seed": 3}}, "cannot be changed in a branch"),
        ({"at_step": 1, "method": "nope"}, "nope"),
    ],
)
def test_bad_input_leaves_nothing(
    closets: Path, tmp_path: Path, kwargs: dict, message: str
) -> None:
    out = tmp_path / "out"
    with pytest.raises(InputError, match=message):
        run_branch(closets, out_dir=out, rrd=False, **kwargs)
    assert not out.exists()


def test_truncated_and_other_platform_logs_are_refused(closets: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(closets.read_bytes()[:20000])
    with pytest.raises(InputError, match="truncated"):
        run_branch(cut, at_step=1, out_dir=tmp_path / "a", rrd=False)
    other = _with_provenance(read_log(closets), cpu="Another CPU")
    with pytest.raises(InputError, match="CPU .*--allow-version-mismatch"):
        run_branch(closets, at_step=1, out_dir=tmp_path / "b", rrd=False, log=other)
    assert not (tmp_path / "b").exists()
    ok = run_branch(
        closets,
        at_step=1,
        out_dir=tmp_path / "c",
        rrd=False,
        log=other,
        allow_version_mismatch=True,
    )
    assert not ok.exact
    assert read_log(ok.mcap_path).start.provenance["branch.exact"].startswith("approximate")


def _with_provenance(log, **values: str):  # type: ignore[no-untyped-def]
    from dataclasses import replace

    return replace(log, start=replace(log.start, provenance={**log.start.provenance, **values}))


def test_another_source_version_is_re_simulated_and_checked(
    closets: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A log of another source tree: its prefix is re-simulated (not restored from its
    snapshot) and compared message by message; identical, the branch is exact and says so."""
    other = _with_provenance(read_log(closets), source_sha256="ab" * 32)
    ok = run_branch(closets, at_step=5, out_dir=tmp_path / "ok", rrd=False, log=other)
    assert ok.exact and ok.checked_elsewhere and ok.restored_at is None
    exact = read_log(ok.mcap_path).start.provenance["branch.exact"]
    assert exact.startswith("exact: prefix re-simulated and checked under another source version")
    found, _ = first_difference(closets, ok.mcap_path)
    assert found is None  # the same settings: the parent, message for message

    # Code that computes another step 2: refused in one line naming the step and channel.
    import explorer.rollout

    real = explorer.rollout._step_record

    def changed(env, step, planned, previous_end):  # type: ignore[no-untyped-def]
        record = real(env, step, planned, previous_end)
        return record if step != 2 else replace(record, coverage=record.coverage / 2)

    from dataclasses import replace

    monkeypatch.setattr(explorer.rollout, "_step_record", changed)
    with pytest.raises(InputError, match="step 2, channel /explog/step") as refused:
        run_branch(closets, at_step=5, out_dir=tmp_path / "bad", rrd=False, log=other)
    assert "another source version" in str(refused.value)
    assert "\n" not in str(refused.value)
    assert not list((tmp_path / "bad").glob("*"))  # nothing under a final name
    approx = run_branch(
        closets,
        at_step=5,
        out_dir=tmp_path / "approx",
        rrd=False,
        log=other,
        allow_version_mismatch=True,
    )
    assert not approx.exact and not approx.checked_elsewhere
    assert "step 2, channel /explog/step" in approx.prefix_note
    exact = read_log(approx.mcap_path).start.provenance["branch.exact"]
    assert exact.startswith("approximate: code: source sha256") and "step 2" in exact


def test_same_choice_recomputes_the_runs_own_goal(closets: Path) -> None:
    from explog.counterfactual import same_choice

    log = read_log(closets)
    with_goal = [k for k, st in enumerate(log.steps) if st.goal is not None]
    assert all(same_choice(log, k, "I_m") for k in with_goal)
    assert not same_choice(log, with_goal[0], "I_v")  # not scored by this log: cannot tell


def test_counterfactual_report_and_resume(closets: Path, tmp_path: Path) -> None:
    from explog.counterfactual import counterfactual

    out = tmp_path / "report"
    rows, skipped = counterfactual(
        [closets], out, steps="8", methods=("I_v",), replicates=1, executor="inline"
    )
    assert skipped == 0 and len(rows) == 1
    (row,) = rows
    assert row.cost_s is not None and row.floor_s is not None
    assert row.branch_time_s == pytest.approx(row.parent_time_s + row.cost_s)
    for name in (
        "counterfactual.md",
        "counterfactual.csv",
        "counterfactual.tex",
        "counterfactual_shares.tex",
        "regret.png",
        "regret.svg",
        "regret.pdf",
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert "\\begin{tabular}" in (out / "counterfactual.tex").read_text()
    assert "## The decisions that mattered most, per run" in (out / "counterfactual.md").read_text()
    markers = sorted(out.rglob("DONE.json"))
    assert len(markers) == 2  # the swap branch and one replicate
    before = [m.stat().st_mtime_ns for m in markers]
    again, _ = counterfactual(
        [closets], out, steps="8", methods=("I_v",), replicates=1, executor="inline"
    )
    assert again == rows
    assert [m.stat().st_mtime_ns for m in markers] == before  # resumed: nothing rerun


def test_a_branched_log_opens_as_any_log(closets: Path, tmp_path: Path) -> None:
    """info prints the provenance, verify passes, replay builds a recording (issue 23)."""
    from typer.testing import CliRunner

    from explog.cli import app
    from explorer.io import sha256_file

    result = run_branch(closets, at_step=4, out_dir=tmp_path / "b", method="I_v", rrd=True)
    assert result.rrd_path is not None and result.rrd_path.is_file()
    runner = CliRunner()
    info = runner.invoke(app, ["info", str(result.mcap_path)])
    assert info.exit_code == 0, info.output
    assert f"sha256 {sha256_file(closets)[:12]}" in info.output
    assert "branched at       decision 4 (takeover)" in info.output
    assert "method: I_m -> I_v" in info.output
    assert "state from        snapshot of decision 4" in info.output
    assert "/explog/snapshot" in info.output
    verify = runner.invoke(app, ["verify", str(result.mcap_path)])
    assert verify.exit_code == 0 and verify.output.startswith("ok "), verify.output
    rrd = tmp_path / "replayed.rrd"
    replay = runner.invoke(app, ["replay", str(result.mcap_path), "--rrd", str(rrd)])
    assert replay.exit_code == 0, replay.output
    assert rrd.is_file() and rrd.stat().st_size > 0


@pytest.mark.parametrize(
    ("kwargs"),
    [
        {"at_step": 4, "method": "I_v"},
        {"at_step": 2, "method": "I_v", "mode": "swap", "replicate": 0},
    ],
)
def test_reproduce_of_a_branched_log_is_bit_for_bit(
    closets: Path, tmp_path: Path, kwargs: dict
) -> None:
    """explog reproduce follows the branch's provenance: the parent up to K, then the branch,
    without the parent's log (moved away here)."""
    import shutil

    from explog.reproduce import reproduce_log

    parent = tmp_path / "parent.mcap"
    shutil.copy(closets, parent)
    result = run_branch(parent, out_dir=tmp_path / "b", rrd=False, **kwargs)
    parent.unlink()
    found = reproduce_log(result.mcap_path)
    assert found.ok and found.mode == "exact" and found.compared == "messages", found.describe()
    text = found.describe()
    assert "bit for bit" in text and "branched log" in text


def test_a_branched_log_without_its_configurations_names_its_parent(
    closets: Path, tmp_path: Path
) -> None:
    """Branched logs whose provenance predates the recorded configurations: the parent's log
    when it is where the provenance says, else one line saying how to reproduce it."""
    from dataclasses import replace

    from explog.branch import logged_branch

    result = run_branch(closets, at_step=3, out_dir=tmp_path / "b", method="I_v", rrd=False)
    log = read_log(result.mcap_path)
    full = logged_branch(log)
    assert full is not None and full.config.method == "I_v" and full.parent.method == "I_m"
    p = {
        k: v
        for k, v in log.start.provenance.items()
        if k not in ("branch.parent_config", "branch.config")
    }
    old = replace(log, start=replace(log.start, provenance=p))
    fallback = logged_branch(old)
    assert fallback is not None and replace(fallback, changes=full.changes) == full
    gone = replace(log, start=replace(log.start, provenance={**p, "branch.parent_log": "x.mcap"}))
    with pytest.raises(InputError, match="reproduce its parent with `explog reproduce x.mcap`"):
        logged_branch(gone)
    assert logged_branch(read_log(closets)) is None


def test_an_interrupted_counterfactual_resumes_without_redoing_finished_branches(
    closets: Path, tmp_path: Path
) -> None:
    """explog counterfactual killed (SIGKILL) after its first finished branch: the rerun keeps
    that branch (its marker untouched) and runs only the others."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from explog.counterfactual import counterfactual

    out = tmp_path / "report"
    args = [sys.executable, "-m", "explog", "counterfactual", str(closets), "--out", str(out)]
    args += ["--steps", "2,4,6,8", "--methods", "I_v", "--executor", "inline"]
    proc = subprocess.Popen(
        args, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 120
        while not list(out.rglob("DONE.json")):
            assert proc.poll() is None, "the counterfactual ended before it was killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = {m: m.stat().st_mtime_ns for m in out.rglob("DONE.json")}
    assert 1 <= len(before) < 4
    assert not (out / "counterfactual.md").exists()  # the report comes at the end
    rows, _ = counterfactual([closets], out, steps="2,4,6,8", methods=("I_v",), executor="inline")
    assert len(rows) == 4 and all(r.cost_s is not None for r in rows)
    after = {m: m.stat().st_mtime_ns for m in out.rglob("DONE.json")}
    assert len(after) == 4
    assert all(after[m] == t for m, t in before.items())  # finished branches not redone


@pytest.mark.slow
def test_counterfactual_on_a_local_ray_instance(closets: Path, tmp_path: Path) -> None:
    """--executor ray on a tiny case: the same rows as inline."""
    from explog.counterfactual import counterfactual

    notes: list[str] = []
    kwargs = {"steps": "8", "methods": ("I_v",)}
    rows, _ = counterfactual(
        [closets], tmp_path / "ray", executor="ray", workers=1, on_note=notes.append, **kwargs
    )
    assert any(n.startswith("ray: ") for n in notes)
    inline, _ = counterfactual([closets], tmp_path / "inline", executor="inline", **kwargs)
    assert [(r.step, r.metric, r.cost_s) for r in rows] == [
        (r.step, r.metric, r.cost_s) for r in inline
    ]
