"""The metric registry: adding a metric is one entry plus its kernel, end to end."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numba as nb
import numpy as np
import pytest

from analysis.recompute import recompute_log
from explorer import registry
from explorer.config import RunConfig
from explorer.errors import InputError
from explorer.metrics import (
    BeamModel,
    MapLayers,
    evaluate_positions,
    evaluate_positions_counted,
)
from explorer.metrics import kernels as K
from explorer.records import RunSummary, StepRecord
from explorer.registry import BeamMap, MetricSpec
from explorer.rollout import metrics_for, rollout
from recorder import RunWriter, read_log


@nb.njit(nogil=True)
def _unknown_cells(feat: np.ndarray, idx: np.ndarray, n: int) -> float:
    """Unknown cells of the beam: with the stop at the first occupied cell, I_v's value."""
    total = 0.0
    for k in range(n):
        total += feat[idx[k], K.F_UNKNOWN]
    return total


@nb.njit(nogil=True)
def _beam_length(feat: np.ndarray, idx: np.ndarray, n: int) -> float:
    return float(n)


DUMMY = MetricSpec(
    "I_dummy", "$I_{dummy}$", False, BeamMap.CURRENT, True, beam_kernel=_unknown_cells
)
PRED_DUMMY = MetricSpec(
    "PI_dummy", "$PI_{dummy}$", True, BeamMap.PREDICTION, True, beam_kernel=_unknown_cells
)
LENGTH = MetricSpec("I_len", "$I_{len}$", False, BeamMap.CURRENT, False, beam_kernel=_beam_length)


@pytest.fixture
def dummy_metrics() -> Iterator[None]:
    for spec in (DUMMY, PRED_DUMMY, LENGTH):
        registry.register(spec)
    try:
        yield
    finally:
        for spec in (DUMMY, PRED_DUMMY, LENGTH):
            registry.unregister(spec.name)


def test_shipped_kernel_slots_are_the_kernels_rows() -> None:
    slots = {m: registry.get(m).kernel_slot for m in registry.SHIPPED_METRICS}
    assert slots == {
        "I_n": None,
        "I_v": K.S_I_V,
        "I_m": K.S_I_M,
        "PI_v": K.S_PI_V,
        "PI_var1": K.S_PI_VAR1,
        "PI_var2": K.S_PI_VAR2,
        "PI_m": K.S_PI_M,
    }


def test_register_refuses_shipped_names_and_kernelless_entries() -> None:
    with pytest.raises(ValueError, match="shipped"):
        registry.register(MetricSpec("I_m", "x", False, BeamMap.CURRENT, False, None, _beam_length))
    with pytest.raises(ValueError, match="beam_kernel"):
        registry.register(MetricSpec("I_x", "x", False, BeamMap.CURRENT, False))
    with pytest.raises(ValueError, match="beam_map"):
        registry.register(MetricSpec("I_x", "x", False, BeamMap.NONE, False, None, _beam_length))
    assert "I_x" not in registry.names()


def test_a_method_exists_only_while_registered(dummy_metrics: None, tmp_path: Path) -> None:
    config = RunConfig(env_path="x.json", method="I_dummy", score_all=True)
    assert not config.uses_prediction or config.score_all
    assert metrics_for(config, with_prediction=False) == ("I_n", "I_v", "I_m", "I_dummy", "I_len")
    assert metrics_for(config, with_prediction=True)[-3:] == ("I_dummy", "PI_dummy", "I_len")
    assert RunConfig(env_path="x.json", method="PI_dummy").uses_prediction
    registry.unregister("I_len")
    with pytest.raises(InputError, match="unknown method 'I_len'"):
        RunConfig(env_path="x.json", method="I_len")


def test_own_kernels_match_the_fused_pass(dummy_metrics: None) -> None:
    """A registered kernel goes through the same traversal, stops and yaw windows as the fused
    pass: unknown cells to the first occupied cell are I_v (current map) and PI_v (prediction
    map) exactly; a full-range beam length counts every cell the traversal lists."""
    rng = np.random.default_rng(3)
    observed = rng.random((40, 50)) < 0.6
    log_odds = np.where(rng.random((40, 50)) < 0.15, 2.0, -1.0).astype(np.float32)
    pred = np.where(rng.random((40, 50)) < 0.2, 0.9, 0.1)
    layers = MapLayers.from_map(log_odds, observed, pred_prob=pred, pred_var=pred * (1 - pred))
    positions = rng.uniform(2, 38, (12, 2))
    model = BeamModel(max_range_cells=20.0)
    values = evaluate_positions(
        layers, positions, ["I_v", "PI_v", "I_dummy", "PI_dummy", "I_len"], model
    )
    assert values["I_dummy"].tobytes() == values["I_v"].tobytes()
    assert values["PI_dummy"].tobytes() == values["PI_v"].tobytes()
    assert values["I_v"].sum() > 0 and (values["I_dummy"] != values["PI_dummy"]).any()
    # Full range: every listed cell, so the beam lengths add up to the fused pass's visits
    # (each of the circle's rays lies in n_yaws * n_beams / n_rays yaw windows).
    counted = evaluate_positions_counted(layers, positions, ["I_v"], model)
    per_ray = model.n_yaws * model.n_beams / (counted.rays_traced / len(positions))
    assert counted.reused and values["I_len"].sum() == per_ray * counted.cell_visits
    with pytest.raises(ValueError, match="pred_prob"):
        evaluate_positions(MapLayers.from_map(log_odds, observed), positions, ["PI_dummy"], model)


def _run(config: RunConfig, out: Path) -> list[object]:
    records = []
    with RunWriter(out, name="run", rrd=True) as writer:
        for record in rollout(config):
            writer.write(record)
            records.append(record)
    return records


def test_registered_metric_runs_end_to_end(
    dummy_metrics: None, two_rooms_path: Path, tmp_path: Path
) -> None:
    """RunConfig(method=...) of a registered metric explores, logs its values (MCAP and .rrd)
    and recomputes offline; being I_v by another path, it explores exactly as I_v does."""
    config = RunConfig(env_path=str(two_rooms_path), method="I_dummy", score_all=True)
    records = _run(config, tmp_path / "dummy")
    baseline = _run(RunConfig(env_path=str(two_rooms_path), method="I_v"), tmp_path / "iv")
    summary = records[-1]
    assert isinstance(summary, RunSummary) and summary.status == "finished"
    steps = [r for r in records if isinstance(r, StepRecord)]
    base_steps = [r for r in baseline if isinstance(r, StepRecord)]
    assert [s.goal for s in steps] == [s.goal for s in base_steps]
    assert (tmp_path / "dummy" / "run.rrd").stat().st_size > 0

    log = read_log(tmp_path / "dummy" / "run.mcap")
    assert log.start.method == "I_dummy" and "I_dummy" in log.start.metrics
    assert log.start.display_names["I_dummy"] == "$I_{dummy}$"
    with_viewpoints = [s for s in log.steps if s.viewpoints.count]
    assert with_viewpoints
    for step in with_viewpoints:
        dummy, iv = step.viewpoints.values["I_dummy"], step.viewpoints.values["I_v"]
        assert dummy.tobytes() == iv.tobytes() and dummy.sum() > 0
        goal = step.goal
        assert goal is not None and goal.information == dummy[goal.viewpoint_index]
    checks = [c for c in recompute_log(log) if c.metric in ("I_dummy", "I_len")]
    assert {c.metric for c in checks} == {"I_dummy", "I_len"}
    assert all(c.max_abs_diff == 0.0 and c.yaw_mismatches == 0 for c in checks)
