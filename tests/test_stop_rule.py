"""The frontier-size stopping rule (planner.stop_frontier_m, docs/method.md 4.6): off by
default and then invisible in the logged configuration; on, a run is the run without it cut at
the first decision where it fires."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from explorer.config import RunConfig
from explorer.errors import InputError
from explorer.records import RunStatus, RunSummary, ScanRecord, StepRecord, Termination
from explorer.rollout import frontier_length_m, rollout


def _with_stop(config: RunConfig, metres: float) -> RunConfig:
    return dataclasses.replace(
        config, planner=dataclasses.replace(config.planner, stop_frontier_m=metres)
    )


def test_default_leaves_the_logged_configuration_unchanged(two_rooms_path: Path) -> None:
    config = RunConfig(env_path=str(two_rooms_path), method="I_m", seed=0)
    assert config.planner.stop_frontier_m == 0.0
    assert "stop_frontier_m" not in config.to_dict()["planner"]
    on = _with_stop(config, 1.0)
    assert on.to_dict()["planner"]["stop_frontier_m"] == 1.0
    assert RunConfig.from_dict(on.to_dict()).planner.stop_frontier_m == 1.0
    assert RunConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), 1e300])
def test_bad_values_are_refused(two_rooms_path: Path, bad: float) -> None:
    config = RunConfig(env_path=str(two_rooms_path), method="I_n", seed=0)
    with pytest.raises(InputError, match="stop_frontier_m"):
        _with_stop(config, bad)


def test_a_run_with_the_rule_is_the_run_without_it_cut(two_rooms_path: Path) -> None:
    base = RunConfig(env_path=str(two_rooms_path), method="I_n", seed=1)
    full = list(rollout(base))
    steps = [r for r in full if isinstance(r, StepRecord)]
    res = base.mapping.resolution_m
    lengths = [frontier_length_m(s.frontiers, res) for s in steps]
    # A threshold that first fires at decision k >= 1: below every earlier decision's total.
    k = next(
        i for i in range(1, len(lengths)) if 0 < lengths[i] < min(lengths[:i]) and steps[i].goal
    )
    threshold = (lengths[k] + min(lengths[:k])) / 2
    cut = list(rollout(_with_stop(base, threshold)))
    summary = cut[-1]
    assert isinstance(summary, RunSummary)
    assert summary.status is RunStatus.FINISHED
    assert summary.termination is Termination.FRONTIER_SIZE
    assert summary.exploration_time_s == steps[k].sim_time_s
    assert summary.coverage == steps[k].coverage
    assert summary.decision_steps == k
    body = cut[1:-1]
    assert len(body) and all(isinstance(r, StepRecord | ScanRecord) for r in body)
    # The same records, in the same order, as the run without the rule up to decision k.
    assert full[1 + len(body)] is steps[k]
    for a, b in zip(body, full[1 : 1 + len(body)], strict=True):
        assert type(a) is type(b)
        if isinstance(a, ScanRecord):
            assert a == b
        else:
            assert isinstance(b, StepRecord)
            assert (a.step, a.sim_time_s, a.coverage, a.goal) == (
                b.step,
                b.sim_time_s,
                b.coverage,
                b.goal,
            )
            assert np.array_equal(a.log_odds, b.log_odds)
            assert np.array_equal(a.frontiers.cells_ij, b.frontiers.cells_ij)
    # A threshold that never fires leaves the run as it was.
    never = list(rollout(_with_stop(base, min(x for x in lengths if x > 0) / 2)))
    assert [type(r) for r in never] == [type(r) for r in full]
    assert never[-1].termination == full[-1].termination == Termination.COMPLETE
