"""End-to-end exploration at tiny size: every non-network method, determinism, invariants."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from explorer.config import RunConfig
from explorer.errors import InputError
from explorer.records import RunStart, RunSummary, ScanRecord, StepRecord
from explorer.rollout import rollout

HOUSEEXPO = Path(__file__).parent / "data" / "0004d52d1aeeb8ae6de39d6bd993e992.json"


def _records(config: RunConfig) -> list:
    return list(rollout(config))


@pytest.mark.parametrize("method", ["I_n", "I_v", "I_m"])
def test_tiny_plan_is_explored(two_rooms_path: Path, method: str) -> None:
    recs = _records(RunConfig(env_path=str(two_rooms_path), method=method, seed=1))
    assert isinstance(recs[0], RunStart) and isinstance(recs[-1], RunSummary)
    summary = recs[-1]
    assert summary.status == "finished"
    assert summary.coverage >= 0.95
    steps = [r for r in recs if isinstance(r, StepRecord)]
    assert steps[-1].goal is None and all(s.goal is not None for s in steps[:-1])
    assert summary.decision_steps == len(steps)
    for s in steps[:-1]:
        vp = s.viewpoints
        assert set(vp.values) == {method}
        assert s.goal is not None and 0 <= s.goal.viewpoint_index < vp.count
        assert vp.frontier_index[s.goal.viewpoint_index] == s.goal.frontier_index
        assert s.goal.utility == pytest.approx(
            s.goal.information * np.exp(-0.05 * s.goal.path_cost_m)
        )
        assert np.allclose(s.path_xy_m[-1], (s.goal.pose.x_m, s.goal.pose.y_m))


def test_same_seed_same_run_and_coverage_never_decreases(two_rooms_path: Path) -> None:
    config = RunConfig(env_path=str(two_rooms_path), method="I_m", seed=4, score_all=True)
    a, b = _records(config), _records(config)
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert type(ra) is type(rb)
        if isinstance(ra, ScanRecord):
            assert ra == rb
        if isinstance(ra, StepRecord):
            assert np.array_equal(ra.log_odds, rb.log_odds)
            assert np.array_equal(ra.observed, rb.observed)
            assert ra.goal == rb.goal
            assert set(ra.viewpoints.values) == {"I_n", "I_v", "I_m"}
            for k in ra.viewpoints.values:
                assert np.array_equal(ra.viewpoints.values[k], rb.viewpoints.values[k])
    scans = [r for r in a if isinstance(r, ScanRecord)]
    cov = np.array([s.coverage for s in scans])
    assert (np.diff(cov) >= 0).all()
    times = np.array([s.sim_time_s for s in scans])
    assert np.allclose(np.diff(times), 0.1)
    c = _records(dataclasses.replace(config, seed=5))
    assert [r.pose for r in c if isinstance(r, ScanRecord)][:5] != [s.pose for s in scans][:5]


def test_start_turn_counts_toward_exploration_time(two_rooms_path: Path) -> None:
    recs = _records(RunConfig(env_path=str(two_rooms_path), method="I_n", seed=0))
    first_step = next(r for r in recs if isinstance(r, StepRecord))
    assert first_step.sim_time_s == pytest.approx(6.3)  # one full turn at 1 rad/s, 10 Hz ticks


@pytest.mark.slow
def test_real_houseexpo_plan_is_explored() -> None:
    recs = _records(RunConfig(env_path=str(HOUSEEXPO), method="I_v", seed=0))
    assert recs[-1].status == "finished" and recs[-1].coverage >= 0.95


def test_time_cap_reports_capped(two_rooms_path: Path) -> None:
    config = RunConfig(env_path=str(two_rooms_path), method="I_v", seed=0)
    config = dataclasses.replace(
        config, planner=dataclasses.replace(config.planner, time_cap_s=7.0)
    )
    summary = _records(config)[-1]
    assert summary.status == "capped" and summary.exploration_time_s >= 7.0


def test_bad_config_values_name_the_field() -> None:
    with pytest.raises(InputError, match="method"):
        RunConfig(env_path="x.json", method="I_z")
    with pytest.raises(InputError, match="max_range_m"):
        dataclasses.replace(RunConfig(env_path="x").sensor, max_range_m=0.0)
    with pytest.raises(InputError, match="resolution_m"):
        dataclasses.replace(RunConfig(env_path="x").mapping, resolution_m=-0.1)
