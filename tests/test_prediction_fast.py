"""The ``fast`` prediction configuration (issue 27): MC dropout in the last decoder blocks only,
``prediction.model`` (what it fixes, what it refuses, what the log records), its variant row,
distillation, and Table I of two named models from one call."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from analysis.frames import setup_hash
from analysis.variants import method_label
from explog.service import build_config
from explorer.config import PREDICTION_MODELS, RunConfig, with_values
from explorer.errors import InputError
from explorer.prediction.infer import Predictor, mc_predict_fast, mc_predict_naive
from explorer.prediction.model import expectation_masks
from tests.prediction_helpers import random_map, tiny_model

FAST = PREDICTION_MODELS["fast"]


@pytest.mark.parametrize("mc_blocks", [None, 5, 3, 2, 1, 0])
def test_dropout_in_the_last_blocks_equals_the_naive_path_with_expectation_masks(
    mc_blocks: int | None,
) -> None:
    """The earlier blocks run once per frontier; the same numbers as n_s full forward passes
    whose masks in those blocks are dropout's expectation (1 - p: the identity)."""
    model = tiny_model(96)
    x = (torch.rand(3, 4, 96, 96, generator=torch.Generator().manual_seed(1)) > 0.5).float()
    keeps = model.draw_keep_masks(torch.Generator().manual_seed(2), (4, 3))
    fast = mc_predict_fast(model, x, keeps, mc_blocks=mc_blocks)
    ref = mc_predict_naive(model, x, expectation_masks(model, keeps, mc_blocks))
    assert torch.allclose(fast.mean, ref.mean, atol=1e-5)
    assert torch.allclose(fast.variance, ref.variance, atol=1e-6)
    if mc_blocks == 0:
        assert float(fast.variance.max()) == 0.0  # no dropout left: every pass the same
    else:
        assert float(fast.variance.max()) > 0.0
    # Masks of ones are not the expectation: inverted dropout would scale by 1/(1-p).
    p = model.config.dropout_p
    expected = expectation_masks(model, keeps, 0)
    assert all(torch.all(k == 1.0 - p) for k in expected)


def test_predictor_with_last_block_dropout_is_deterministic_and_matches_naive() -> None:
    predictor = Predictor(tiny_model(96), mc_blocks=1)
    log_odds, observed = random_map()
    centroids = np.array([[40.0, 50.0], [70.0, 90.0]])
    a = predictor.predict(log_odds, observed, centroids, seed=3, step=2, n_samples=4)
    b = predictor.predict(log_odds, observed, centroids, seed=3, step=2, n_samples=4, fast=False)
    np.testing.assert_allclose(a.mean, b.mean, atol=1e-5)
    np.testing.assert_allclose(a.variance, b.variance, atol=1e-6)


def test_prediction_model_field(two_rooms_path: Path) -> None:
    default = build_config(two_rooms_path, "PI_m", 0)
    assert default.prediction.model == "cpu" and default.prediction.mc_dropout_blocks == 5
    logged = default.to_dict()["prediction"]
    # Left out at their defaults: old logs' hashes and sweep resume keys hold.
    assert "model" not in logged and "mc_dropout_blocks" not in logged
    fast = build_config(two_rooms_path, "PI_m", 0, prediction__model="fast")
    assert fast.prediction.weights_path == FAST.weights_path
    assert fast.prediction.n_samples == FAST.n_samples == 4
    assert fast.prediction.mc_dropout_blocks == FAST.mc_dropout_blocks == 1
    logged = fast.to_dict()["prediction"]
    assert logged["model"] == "fast" and logged["n_samples"] == FAST.n_samples
    assert logged["mc_dropout_blocks"] == FAST.mc_dropout_blocks
    assert RunConfig.from_dict(fast.to_dict()) == fast  # a log's configuration replays
    # An explicit value of a field the model fixes is refused, even the cpu default.
    for extra in (
        {"prediction__n_samples": 10},
        {"prediction__mc_dropout_blocks": 5},
        {"prediction__weights_path": "tests/data/other.safetensors"},
    ):
        with pytest.raises(InputError, match="prediction.model=fast fixes prediction"):
            build_config(two_rooms_path, "PI_m", 0, prediction__model="fast", **extra)
    with pytest.raises(InputError, match="prediction.model=fast fixes prediction.n_samples"):
        with_values(fast, {"prediction.n_samples": 7})
    # The value it fixes is fine; switching back to cpu restores cpu's values.
    same = {"prediction.n_samples": FAST.n_samples, "prediction.weights_path": FAST.weights_path}
    assert with_values(fast, same) == fast
    assert with_values(fast, {"prediction.model": "cpu"}) == default
    with pytest.raises(InputError, match="prediction.model takes one of cpu, fast"):
        build_config(two_rooms_path, "PI_m", 0, prediction__model="tiny")
    # cpu fixes nothing: other n_s stay allowed there.
    assert (
        build_config(two_rooms_path, "PI_m", 0, prediction__n_samples=4).prediction.n_samples == 4
    )


def test_fast_variant_row_and_one_setup(two_rooms_path: Path) -> None:
    default = build_config(two_rooms_path, "PI_m", 0).to_dict()
    fast = build_config(two_rooms_path, "PI_m", 0, prediction__model="fast").to_dict()
    assert method_label("PI_m", fast) == "PI_m (fast)"
    assert method_label("PI_m", default) == "PI_m"
    # The variant and the n_s it fixes are not another setup; a cpu run at other n_s is.
    assert setup_hash(fast) == setup_hash(default)
    for other in ({"prediction__n_samples": 3}, {"prediction__mc_dropout_blocks": 1}):
        cpu = build_config(two_rooms_path, "PI_m", 0, **other).to_dict()
        assert method_label("PI_m", cpu) == "PI_m" and setup_hash(cpu) != setup_hash(default)


def test_fast_run_records_the_model_and_info_shows_it(two_rooms_path: Path, tmp_path: Path) -> None:
    from explog.commands.logs import describe_log
    from explog.service import run_experiment
    from recorder import read_log

    config = build_config(two_rooms_path, "PI_m", 0, prediction__model="fast")
    config = dataclasses.replace(
        config, planner=dataclasses.replace(config.planner, time_cap_s=1.0)
    )
    run_experiment(config, tmp_path / "fast", rrd=False, background=False)
    log = read_log(tmp_path / "fast" / "run.mcap")
    assert log.start.config["prediction"]["model"] == "fast"
    assert log.start.config["prediction"]["n_samples"] == FAST.n_samples
    assert log.start.config["prediction"]["mc_dropout_blocks"] == FAST.mc_dropout_blocks
    sidecar = Path(__file__).parents[1] / (FAST.weights_path + ".sha256")
    assert log.start.inputs["weights_sha256"] == sidecar.read_text().split()[0]
    text = describe_log(tmp_path / "fast" / "run.mcap")
    assert f"model fast: {FAST.weights_path}, n_s {FAST.n_samples}" in text
    assert "MC dropout in the last 1 decoder block(s)" in text


def _dataset(tmp_path: Path) -> Path:
    from explorer.training.builder import build_dataset
    from explorer.training.dataset import DatasetConfig
    from tests.test_prediction_train import _fake_plan

    cfg = DatasetConfig(
        out_dir=str(tmp_path / "ds"),
        train_plans=2,
        val_plans=1,
        test_plans=1,
        samples_per_plan=4,
        crop_size=160,
    )
    build_dataset(cfg, workers=1, progress=False, plan_fn=_fake_plan)
    return Path(cfg.out_dir)


def test_evaluate_two_named_models_side_by_side(tmp_path: Path) -> None:
    from explog.commands.prediction import evaluate_models

    data = _dataset(tmp_path)
    report = evaluate_models(["cpu", "fast"], [data], progress=False, with_latency=False)
    rows = [line for line in report.text.splitlines() if line.startswith("| ")]
    assert [r.split(" | ")[0] for r in rows[1:]] == [
        "| paper (its data, RTX 3090)",
        "| cpu, unknown cells",
        "| fast, unknown cells",
        "| cpu, all cells",
        "| fast, all cells",
    ]
    assert "F1 fast - cpu:" in report.text
    tables = report.data[str(data)]
    assert set(tables) == {"cpu", "fast"} and tables["cpu"]["n_samples"] == 4
    with pytest.raises(InputError, match="--model takes names among cpu, fast"):
        evaluate_models(["cpu", "gpu"], [data], progress=False, with_latency=False)


def test_distillation_trains_on_the_teachers_mean(tmp_path: Path) -> None:
    from explorer.prediction.configs import ExperimentConfig, TrainConfig
    from explorer.prediction.weights import save_weights
    from explorer.training.train import teacher_means, train
    from tests.prediction_helpers import tiny_config

    data = _dataset(tmp_path)
    save_weights(tmp_path / "teacher.st", tiny_model(96))
    exp = ExperimentConfig(
        name="student",
        model=tiny_config(96),
        train=TrainConfig(batch_size=4, epochs=1, teacher=str(tmp_path / "teacher.st")),
    )
    result = train(
        exp, data_dir=data, run_dir=tmp_path / "r", weights_out=tmp_path / "s.st", progress=False
    )
    assert result is not None and np.isfinite(result.best_val_loss)
    cached = list((tmp_path / "r").glob("teacher_train_*.npy"))
    assert len(cached) == 1  # a resumed run reads the same targets
    means = teacher_means(tmp_path / "teacher.st", data, "train", cache=tmp_path / "r")
    assert means.shape == (8, 80, 80) and 0.0 <= float(means.min()) <= float(means.max()) <= 1.0


def test_model_costs_time_each_named_model() -> None:
    from explorer.training.latency import model_costs

    (cost,) = model_costs(("fast",), n_frontiers=1, repeats=1)
    assert cost.name == "fast" and cost.n_samples == FAST.n_samples
    assert cost.encoder_ms > 0 and cost.decoder_ms > 0
    assert "MC dropout in the last block, n_s = 4" in cost.line()
