"""Ground truth as a yardstick (issue 24): the perfect predictor, variant rows, the information
a viewpoint really gives (against a brute force), observable coverage, calibration."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from analysis.frames import setup_hash
from analysis.realised import realised_positions, realised_reference
from analysis.variants import display_label, method_label, sorted_labels, split_label
from explog.service import build_config, load_predictor
from explorer.config import RunConfig
from explorer.errors import InputError
from explorer.mapping.raycast import beam_angles
from explorer.metrics import uniform_fsmi_beam
from explorer.metrics.reference import cast_rays
from explorer.metrics.scoring import BeamModel, MapLayers
from explorer.prediction import crops
from explorer.prediction.oracle import GroundTruthPredictor


def _small_world(seed: int, shape: tuple[int, int] = (30, 34)) -> tuple[np.ndarray, MapLayers]:
    rng = np.random.default_rng(seed)
    gt = rng.random(shape) < 0.15
    gt[0, :] = gt[-1, :] = gt[:, 0] = gt[:, -1] = True
    observed = rng.random(shape) < 0.5
    log_odds = np.where(rng.random(shape) < 0.5, -1.0, 1.2).astype(np.float32)
    return gt, MapLayers.from_map(log_odds, observed)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_realised_information_matches_the_brute_force(seed: int) -> None:
    gt, layers = _small_world(seed)
    model = BeamModel(n_beams=12, max_range_cells=9.0, n_yaws=8)
    pos = np.random.default_rng(10 + seed).uniform(2, 28, (6, 2))
    fast = realised_positions(gt, layers, pos, model)
    slow = realised_reference(gt, layers, pos, model)
    assert (fast.new_cells == slow.new_cells).all()
    np.testing.assert_allclose(fast.fsmi, slow.fsmi, rtol=1e-12, atol=1e-12)
    # Per-yaw casting (a field of view that allows no ray reuse) gives the same cells.
    odd = dataclasses.replace(model, fov_rad=1.3)
    a, b = realised_positions(gt, layers, pos, odd), realised_reference(gt, layers, pos, odd)
    assert (a.new_cells == b.new_cells).all()


def test_realised_fsmi_is_the_fsmi_of_a_certain_reading() -> None:
    """Realised FSMI = the closed form with the termination map set to the ground truth (0/1,
    up to the kernels' 1e-6 clamp)."""
    gt, layers = _small_world(3)
    model = BeamModel(n_beams=9, max_range_cells=12.0, n_yaws=4)
    u0, v0 = 15.5, 16.2
    got = realised_positions(gt, layers, np.array([[u0, v0]]), model).fsmi[0, 1]
    angles = beam_angles(float(model.yaws_rad[1]), model.fov_rad, model.n_beams)
    rows, cols, counts = cast_rays(u0, v0, angles, model.max_range_cells, gt.shape)
    want = 0.0
    for b in range(len(angles)):
        r, c = rows[b, 1 : counts[b]], cols[b, 1 : counts[b]]
        want += uniform_fsmi_beam(
            gt[r, c].astype(np.float64), layers.prob[r, c], model.delta_occ, model.delta_free, 1
        )
    assert got == pytest.approx(want, rel=1e-4)


def test_a_fully_known_map_gives_no_new_cells() -> None:
    gt, _ = _small_world(4)
    layers = MapLayers.from_map(np.where(gt, 2.0, -2.0), np.ones(gt.shape, bool))
    real = realised_positions(gt, layers, np.array([[10.5, 10.5], [20.2, 5.7]]), BeamModel())
    assert (real.new_cells == 0).all()


def test_the_perfect_predictor_is_the_ground_truth_with_zero_variance() -> None:
    gt = np.random.default_rng(0).random((120, 150)) < 0.3
    centroids = np.array([[10.2, 140.6], [60.0, 70.0]])
    pred = GroundTruthPredictor(gt).predict(gt, gt, centroids, seed=0, step=0)
    assert pred.mean.shape == (2, 80, 80) and not pred.variance.any()
    np.testing.assert_array_equal(pred.offsets_ij, crops.area_offset_ij(centroids))
    i0, j0 = pred.offsets_ij[1]
    np.testing.assert_array_equal(pred.mean[1], gt[i0 : i0 + 80, j0 : j0 + 80])
    # Outside the map counts as occupied, as in the training target.
    assert pred.mean[0, :, -1].all()


def test_ground_truth_source_config(two_rooms_path: Path) -> None:
    default = build_config(two_rooms_path, "PI_m", 0)
    assert "source" not in default.to_dict()["prediction"]  # default bytes unchanged
    oracle = build_config(two_rooms_path, "PI_m", 0, prediction__source="ground_truth")
    assert oracle.to_dict()["prediction"]["source"] == "ground_truth"
    assert RunConfig.from_dict(oracle.to_dict()) == oracle
    assert RunConfig.from_dict(default.to_dict()) == default
    assert load_predictor(oracle) is None  # no weights, no torch
    for method in ("PI_var1", "PI_var2", "I_m"):
        with pytest.raises(InputError, match="ground_truth"):
            build_config(two_rooms_path, method, 0, prediction__source="ground_truth")
    with pytest.raises(InputError, match="prediction.source takes one of"):
        build_config(two_rooms_path, "PI_m", 0, prediction__source="perfect")
    # Variant fields stay out of the setup hash: oracle and network runs are one setup.
    assert setup_hash(oracle.to_dict()) == setup_hash(default.to_dict())


def test_variant_labels() -> None:
    oracle = {"prediction": {"source": "ground_truth"}}
    assert method_label("PI_m", oracle) == "PI_m (oracle)"
    assert method_label("PI_m", {"prediction": {}}) == "PI_m"
    assert split_label("PI_m (oracle)") == ("PI_m", "oracle")
    assert display_label("PI_m (oracle)") == "$PI_m$ (oracle)"
    labels = ["PI_m (oracle)", "I_n", "PI_m", "PI_v (oracle)", "PI_v", "mine"]
    assert sorted_labels(labels) == [
        "I_n",
        "PI_v",
        "PI_v (oracle)",
        "PI_m",
        "PI_m (oracle)",
        "mine",
    ]


def test_oracle_runs_end_to_end_with_their_own_rows(two_rooms_path: Path, tmp_path: Path) -> None:
    from analysis.aggregate import exploration_table, select_runs
    from analysis.loading import load_runs
    from analysis.stats import paired_tests
    from explog.service import run_experiment
    from recorder import read_log

    for method in ("PI_m", "I_m"):
        for seed in (0, 1):
            source = {"prediction__source": "ground_truth"} if method == "PI_m" else {}
            config = build_config(two_rooms_path, method, seed, **source)
            run_experiment(config, tmp_path / f"{method}{seed}", rrd=False, background=False)
    log = read_log(tmp_path / "PI_m0" / "run.mcap")
    assert log.start.config["prediction"]["source"] == "ground_truth"
    assert "weights_sha256" not in log.start.inputs
    # The log keeps the cells the prediction map uses (NaN elsewhere): all of them exact 0.
    assert all(
        np.nan_to_num(s.prediction.variance).max(initial=0) == 0
        for s in log.steps
        if s.prediction is not None
    )
    runs = load_runs(tmp_path, cache_dir=tmp_path / "cache")
    assert sorted(set(runs["method"])) == ["I_m", "PI_m (oracle)"]
    counted = select_runs(runs).counted
    table = exploration_table(counted)
    assert table.filter(pl.col("method") == "PI_m (oracle)")["n"].to_list() == [2]
    tests = paired_tests(counted, reference="PI_m (oracle)")
    assert tests["method"].to_list() == ["I_m"]


def test_observable_coverage_reads_one_when_only_sealed_pockets_are_left(tmp_path: Path) -> None:
    """A room with a sealed closet (free inside, walls all round): the run ends finished below
    full coverage, and observable coverage reads 1.000."""
    from types import SimpleNamespace

    from analysis.observable import log_coverage_observable
    from explorer.records import RunStart, RunSummary, StepRecord
    from explorer.rollout import rollout
    from explorer.world.gridmap import grid_plan_json

    occ = np.zeros((30, 40), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[20:29, 28:39] = True  # the closet's walls, in a corner ...
    occ[21:27, 29:37] = False  # ... around a sealed free inside
    plan = tmp_path / "closet.json"
    plan.write_text(grid_plan_json(occ[::-1], 0.1, (0.0, 0.0), "closet"))
    config = build_config(plan, "I_n", 0)
    records = list(rollout(config))
    start = next(r for r in records if isinstance(r, RunStart))
    summary = records[-1]
    assert isinstance(summary, RunSummary) and summary.status == "finished"
    assert summary.coverage < 0.96  # the closet's 48 free cells were never seen
    assert summary.coverage_observable == pytest.approx(1.0)  # the rollout's, at the end
    # and the analysis's own, for logs without it (no summary here)
    log = SimpleNamespace(start=start, steps=[r for r in records if isinstance(r, StepRecord)])
    assert log_coverage_observable(log) == pytest.approx(1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_run_coverage_observable_equals_the_whole_observable_set(seed: int) -> None:
    """The rollout asks only about the free cells its map did not observe, from the poses
    within reach of one: the same value as from the whole observable set."""
    from explorer.observable import coverage_observable, observable_free, run_coverage_observable

    rng = np.random.default_rng(seed)
    occ = rng.random((40, 50)) < 0.12
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[25:35, 30:45] = True
    occ[27:33, 32:43] = False  # a sealed pocket
    observed = rng.random(occ.shape) < (0.3 + 0.3 * seed)
    params = {"radius_cells": 1.5, "range_cells": 12.0}
    whole = observable_free(occ, **params)
    expected = coverage_observable(whole, ~occ, observed)
    assert run_coverage_observable(occ, observed, **params) == expected
    targets = ~occ & ~observed
    np.testing.assert_array_equal(observable_free(occ, **params, targets=targets), whole & targets)


def test_agreement_of_a_metric_that_equals_the_realised_information() -> None:
    from analysis.agreement import REALISED_SCHEMA, agreement_steps, agreement_table

    cells = [5, 9, 1, 7]
    rows = []
    for metric, values in (("exact", cells), ("reversed", [-c for c in cells]), ("I_n", [1] * 4)):
        for k, (v, c) in enumerate(zip(values, cells, strict=True)):
            rows.append((0, 0.3, k, metric, float(v), 0, c, float(c), 9))
    frame = pl.DataFrame(rows, schema=REALISED_SCHEMA, orient="row")
    steps = agreement_steps(frame).sort("metric")
    assert steps["tau_cells"].to_list() == [None, 1.0, -1.0]  # I_n, exact, reversed
    assert steps["top1"].to_list() == [False, True, False]
    assert steps["regret_cells"].to_list() == [4.0, 0.0, 8.0]  # I_n picks the first
    table = agreement_table(steps)
    assert set(table["band"]) == {"< 50%", "all"}


def test_info_prints_observable_coverage_on_request() -> None:
    """``explog info`` prints the coverage_observable a log records (schema 2.2 on); for an
    older log ``--observable`` computes it and plain ``info`` stays cheap."""
    from typer.testing import CliRunner

    from explog.cli import app

    root = Path(__file__).resolve().parents[1]
    log = str(root / "datasets/reference_logs/env1_I_m_s0.mcap")
    recorded = CliRunner().invoke(app, ["info", log])
    assert recorded.exit_code == 0, recorded.output
    line = next(x for x in recorded.output.splitlines() if x.startswith("coverage (obs.)"))
    assert float(line.split()[2]) >= 0.99 and "(end of run)" in line
    old = str(root / "tests/data/schema_2_0.mcap")
    plain = CliRunner().invoke(app, ["info", old])
    assert plain.exit_code == 0 and "coverage (obs.)   - (pass --observable)" in plain.output
    full = CliRunner().invoke(app, ["info", old, "--observable"])
    assert full.exit_code == 0, full.output
    line = next(x for x in full.output.splitlines() if x.startswith("coverage (obs.)"))
    assert 0 < float(line.split()[2]) <= 1 and "last step's map" in line


def test_realised_steps_csv_only_where_the_caller_asks(tmp_path: Path) -> None:
    """The section writes its per-step agreement rows (megabytes for a study) only with
    ``steps_csv``; the agreement table itself always."""
    from analysis import ground_truth as gt
    from analysis.aggregate import select_runs
    from analysis.loading import load_runs
    from explorer.paths import PROJECT_ROOT

    log = PROJECT_ROOT / "datasets" / "reference_logs" / "two_rooms_PI_m_s0_all.mcap"
    counted = select_runs(load_runs([log], cache_dir=tmp_path / "cache")).counted
    for asked in (False, True):
        out = tmp_path / str(asked)
        out.mkdir()
        lines = gt.section(counted, out, cache_dir=tmp_path / "cache", steps_csv=asked)
        assert "### Realised information per metric" in lines
        assert (out / "realised_agreement.csv").exists()
        assert (out / "realised_steps.csv").exists() is asked


def test_an_interrupted_run_skips_observable_coverage(two_rooms_path: Path) -> None:
    """A stop stays prompt: an interrupted run's summary has no coverage_observable."""
    from explorer.records import RunSummary
    from explorer.rollout import rollout

    calls = iter(range(1_000_000))
    records = list(
        rollout(build_config(two_rooms_path, "I_n", 0), should_stop=lambda: next(calls) > 40)
    )
    summary = records[-1]
    assert isinstance(summary, RunSummary) and summary.status == "interrupted"
    assert summary.coverage_observable is None
