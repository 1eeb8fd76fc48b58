"""The public loaders: schemas, recursive discovery, the content-keyed cache, bad logs."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import analysis
from analysis import loading
from explorer.errors import InputError
from explorer.io import sha256_file

REFERENCE = Path(__file__).resolve().parents[1] / "datasets" / "reference_logs"
ALL = REFERENCE / "two_rooms_PI_m_s0_all.mcap"


@pytest.fixture(scope="module")
def frames(tmp_path_factory: pytest.TempPathFactory) -> analysis.Frames:
    cache = tmp_path_factory.mktemp("cache")
    return analysis.load_frames(REFERENCE, cache_dir=cache)


def test_loaders_find_every_mcap_recursively_with_their_schemas(frames, tmp_path) -> None:
    assert frames.runs.schema == pl.Schema(analysis.RUN_SCHEMA)
    assert frames.steps.schema == pl.Schema(analysis.STEP_SCHEMA)
    assert frames.viewpoints.schema == pl.Schema(analysis.VIEWPOINT_SCHEMA)
    assert frames.coverage.schema == pl.Schema(analysis.COVERAGE_SCHEMA)
    assert sorted(frames.runs["env"]) == ["env1", "two_rooms"]
    assert set(frames.runs["status"]) == {"finished"}
    nested = tmp_path / "a" / "b"
    nested.mkdir(parents=True)
    shutil.copy(ALL, nested / "x.mcap")
    shutil.copy(ALL, tmp_path / "killed.mcap.partial")  # a killed writer's file
    (tmp_path / "notes.txt").write_text("not a log")
    assert analysis.find_logs(tmp_path) == [nested / "x.mcap", tmp_path / "killed.mcap.partial"]


def test_steps_and_coverage_follow_the_log(frames) -> None:
    from recorder import read_log

    log = read_log(ALL)
    steps = frames.steps.filter(pl.col("log") == str(ALL))
    assert steps["step"].to_list() == [s.step for s in log.steps]
    assert steps["previous_goal_end"][0] == "start"
    assert steps["previous_goal_end"][1:].to_list() == [
        str(s.previous_goal_end) for s in log.steps[1:]
    ]
    assert set(steps["previous_goal_end"][1:]) <= {
        "reached",
        "cleared",
        "unseen",
        "given_up",
        "stuck",
        "blocked",
    }
    final = steps.row(-1, named=True)
    assert final["goal_frontier"] is None and log.steps[-1].goal is None
    assert steps["utility"][0] == log.steps[0].goal.utility
    assert (steps["step_s"].drop_nulls() > 0).all()
    cov = frames.coverage.filter(pl.col("log") == str(ALL))
    assert len(cov) == len(log.scans)
    assert (np.diff(cov["coverage"].to_numpy()) >= 0).all()


def test_viewpoints_reproduce_the_runs_own_choice(frames) -> None:
    vp = frames.viewpoints.filter(pl.col("log") == str(ALL))
    assert set(vp["metric"]) == set(analysis.load_runs(ALL)["metrics"][0].split(","))
    assert vp["cost_matches_log"].drop_nulls().all()
    own = vp.filter(pl.col("metric") == "PI_m")
    # The planner's rule applied to the logged values and recomputed costs picks the goal.
    assert (own["metric_choice"] == own["chosen"]).all()
    from recorder import read_log

    # One goal per step but the final one.
    assert own["chosen"].sum() == len(read_log(ALL).steps) - 1
    per_step = vp.group_by("step", "metric").agg(pl.col("metric_choice").sum())
    assert set(per_step["metric_choice"]) <= {0, 1}
    # The offline comparison values the frontiers by the same rule: for the run's own metric its
    # best frontier is the logged goal's, at the logged utility, and the run has no regret.
    from analysis import compare

    fv = compare.frontier_values(vp.filter(pl.col("metric") == "PI_m"))
    for st in read_log(ALL).steps:
        if st.goal is None:
            continue
        mine = fv.filter(pl.col("step") == st.step).sort("frontier")
        utilities = mine["frontier_utility"].to_list()
        best = utilities.index(max(utilities))
        assert mine["frontier"][best] == st.goal.frontier_index, st.step
        assert utilities[best] == pytest.approx(st.goal.utility, rel=1e-12), st.step
    regret = compare.regret(compare.decisions(vp, frames.runs))
    own_regret = regret.filter(pl.col("metric") == "PI_m")
    assert len(own_regret) == own["chosen"].sum() and (own_regret["regret"] == 0.0).all()


def test_second_load_reads_the_cache_not_the_log(tmp_path, monkeypatch) -> None:
    cache = tmp_path / "cache"
    first = analysis.load_frames(ALL, cache_dir=cache)
    sha = sha256_file(ALL)
    assert sorted(p.name for p in (cache / f"v{loading.CACHE_VERSION}" / sha).iterdir()) == [
        "coverage.parquet",
        "runs.parquet",
        "steps.parquet",
        "viewpoints.parquet",
    ]

    def no_reading(path):
        raise AssertionError("read_log called although the cache holds the frames")

    monkeypatch.setattr(loading, "read_log", no_reading)
    copy = tmp_path / "moved" / "copy.mcap"  # same bytes elsewhere: same entry
    copy.parent.mkdir()
    shutil.copy(ALL, copy)
    second = analysis.load_frames(copy, cache_dir=cache)
    for kind in loading.KINDS:
        a, b = getattr(first, kind), getattr(second, kind)
        assert a.drop("log").equals(b.drop("log")), kind
    assert set(second.runs["log"]) == {str(copy)}


def test_unreadable_log_is_skipped_with_one_warning(tmp_path) -> None:
    shutil.copy(ALL, tmp_path / "good.mcap")
    bad = tmp_path / "sub" / "bad.mcap"
    bad.parent.mkdir()
    bad.write_bytes(b"not an mcap file")
    lines: list[str] = []
    runs = analysis.load_runs(tmp_path, cache_dir=tmp_path / "c", on_warning=lines.append)
    assert len(lines) == 1 and str(bad) in lines[0] and "not an MCAP file" in lines[0]
    row = runs.filter(pl.col("log") == str(bad)).row(0, named=True)
    assert row["status"] == "corrupt" and "not an MCAP file" in row["problem"]
    lines.clear()
    steps = analysis.load_steps(tmp_path, cache_dir=tmp_path / "c", on_warning=lines.append)
    assert len(lines) == 1 and set(steps["log"]) == {str(tmp_path / "good.mcap")}


def test_cache_is_never_under_datasets(tmp_path) -> None:
    with pytest.raises(InputError, match="datasets"):
        analysis.load_runs(ALL, cache_dir=tmp_path / "datasets" / "cache")


def test_a_log_renamed_or_removed_while_loading_is_followed_or_skipped(
    tmp_path, monkeypatch
) -> None:
    from analysis import loading

    shutil.copy(ALL, tmp_path / "done.mcap")  # its writer renamed done.mcap.partial
    listed = [tmp_path / "done.mcap.partial", tmp_path / "gone.mcap"]
    monkeypatch.setattr(loading, "find_logs", lambda source: listed)
    warnings: list[str] = []
    runs = loading.load_runs(tmp_path, use_cache=False, on_warning=warnings.append)
    assert runs["log"].to_list() == [str(tmp_path / "done.mcap")]
    assert runs["status"].to_list() == ["finished"]
    assert len(warnings) == 1 and "gone.mcap: removed while the logs were being read" in warnings[0]
    # A finished log that is listed as well is read once, not twice, and not warned about.
    listed[1] = tmp_path / "done.mcap"
    runs = loading.load_runs(tmp_path, use_cache=False, on_warning=warnings.append)
    assert runs["log"].to_list() == [str(tmp_path / "done.mcap")]
    assert len(warnings) == 1
