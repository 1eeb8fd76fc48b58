"""Dataset building from a record stream, and a tiny training run that checkpoints and resumes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from explorer.errors import InputError
from explorer.prediction import crops
from explorer.prediction.configs import ExperimentConfig, TrainConfig
from explorer.prediction.weights import load_weights
from explorer.records import FrontierSet, Pose2D, StepRecord, ViewpointSet
from explorer.training.builder import build_dataset
from explorer.training.dataset import (
    DatasetConfig,
    PlanSamples,
    load_split,
    read_manifest,
    samples_from_steps,
    write_plan_file,
)
from explorer.training.train import train
from tests.prediction_helpers import tiny_config


def _fake_steps(n_steps: int, shape: tuple[int, int], seed: int) -> list[StepRecord]:
    """A tiny stand-in for the rollout's StepRecords: a growing observed disc, 2 frontiers."""
    rng = np.random.default_rng(seed)
    h, w = shape
    ii, jj = np.mgrid[0:h, 0:w]
    out = []
    for k in range(n_steps):
        observed = (ii - h / 2) ** 2 + (jj - w / 2) ** 2 < (8 + 6 * k) ** 2
        log_odds = np.where(observed, -1.0, 0.0).astype(np.float32)
        log_odds[observed & (jj % 17 == 0)] = 2.0
        cents = rng.uniform(0, min(h, w), (2, 2))
        out.append(
            StepRecord(
                step=k,
                sim_time_s=float(k),
                coverage=0.0,
                pose=Pose2D(0.0, 0.0, 0.0),
                log_odds=log_odds,
                observed=observed,
                frontiers=FrontierSet(np.zeros((0, 2), np.int32), np.zeros(3, np.int64), cents),
                viewpoints=ViewpointSet.empty(),
                goal=None,
                path_xy_m=np.zeros((0, 2)),
                prediction=None,
            )
        )
    return out


def _gt(shape: tuple[int, int]) -> np.ndarray:
    _, jj = np.mgrid[0 : shape[0], 0 : shape[1]]
    return (jj % 17 == 0) | (jj < 3)


def test_samples_from_steps_keeps_a_uniform_subset_with_the_right_crops() -> None:
    steps = _fake_steps(5, (70, 90), seed=0)
    s = samples_from_steps(
        steps, _gt((70, 90)), max_samples=4, rng=np.random.default_rng(1), crop_size=96
    )
    assert s.codes.shape == (4, 96, 96) and s.target.shape == (4, 96, 96)
    assert s.steps_seen == 5 and s.pairs_seen == 10
    pairs = list(zip(s.step, s.frontier, strict=True))
    assert pairs == sorted(pairs)
    for k in range(4):
        rec = steps[int(s.step[k])]
        cent = rec.frontiers.centroids_ij[[int(s.frontier[k])]]
        np.testing.assert_array_equal(
            s.codes[k], crops.input_codes(rec.log_odds, rec.observed, cent, size=96)[0]
        )
        np.testing.assert_array_equal(
            s.target[k], crops.target_crops(_gt((70, 90)), cent, size=96)[0]
        )


def _fake_plan(seed: int, split: str, config: DatasetConfig) -> dict:
    from explorer.training.dataset import plan_file, plan_row

    steps = _fake_steps(6, (70, 90), seed=seed)
    rng = np.random.default_rng(seed)
    s = samples_from_steps(
        steps,
        _gt((70, 90)),
        max_samples=config.samples_per_plan,
        rng=rng,
        crop_size=config.crop_size,
    )
    path = plan_file(config, seed, split)
    write_plan_file(path, s, seed=seed)
    return plan_row(path, seed, split)


def _dataset(tmp_path: Path) -> DatasetConfig:
    cfg = DatasetConfig(
        out_dir=str(tmp_path / "ds"),
        train_plans=3,
        val_plans=1,
        test_plans=1,
        samples_per_plan=6,
        crop_size=128,
    )
    build_dataset(cfg, workers=1, progress=False, plan_fn=_fake_plan)
    return cfg


def test_build_is_resumable_and_split_by_plan(tmp_path: Path) -> None:
    cfg = _dataset(tmp_path)
    manifest = read_manifest(cfg.out_dir)
    assert manifest["totals"] == {"train": 18, "val": 6, "test": 6}
    assert [r["split"] for r in manifest["plans"]] == ["train"] * 3 + ["val", "test"]
    calls: list[int] = []

    def counting(seed: int, split: str, config: DatasetConfig) -> dict:
        calls.append(seed)
        return _fake_plan(seed, split, config)

    (Path(cfg.out_dir) / "train" / "plan_100001.npz").unlink()
    build_dataset(cfg, workers=1, progress=False, plan_fn=counting)
    assert calls == [100001]  # only the missing plan is explored again
    assert read_manifest(cfg.out_dir)["totals"] == manifest["totals"]
    data = load_split(cfg.out_dir, "train", size=96)
    assert data.codes.shape == (18, 96, 96) and data.target.dtype == np.uint8
    with pytest.raises(InputError, match="no dataset manifest"):
        load_split(tmp_path / "nowhere", "train", size=96)


def test_plan_file_round_trip_unpacks_the_target(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    target = rng.random((2, 128, 128)) < 0.3
    s = PlanSamples(
        codes=np.zeros((2, 128, 128), np.uint8),
        target=target,
        step=np.zeros(2, np.int32),
        frontier=np.arange(2, dtype=np.int32),
        centroid_ij=np.zeros((2, 2)),
        steps_seen=1,
        pairs_seen=2,
    )
    path = tmp_path / "train" / "plan_1.npz"
    write_plan_file(path, s, seed=1)
    with np.load(path) as z:
        np.testing.assert_array_equal(np.unpackbits(z["target_bits"], axis=-1), target)


def test_tiny_training_checkpoints_and_resumes_to_the_same_weights(tmp_path: Path) -> None:
    ds = _dataset(tmp_path)
    exp = ExperimentConfig(
        name="tiny",
        model=tiny_config(96),
        train=TrainConfig(batch_size=4, epochs=2, lr_schedule="cosine"),
    )
    # 18 samples / batch 4 = 5 steps per epoch.
    full = train(
        exp,
        data_dir=ds.out_dir,
        run_dir=tmp_path / "a",
        weights_out=tmp_path / "a.st",
        progress=False,
    )
    assert full is not None and full.epochs_done == 2 and len(full.history) == 2
    assert np.isfinite(full.history[-1]["val_loss"])
    stopped = train(
        exp,
        data_dir=ds.out_dir,
        run_dir=tmp_path / "b",
        weights_out=tmp_path / "b.st",
        progress=False,
        max_steps=7,
    )
    assert stopped is None and (tmp_path / "b" / "checkpoint.pt").is_file()
    resumed = train(
        exp,
        data_dir=ds.out_dir,
        run_dir=tmp_path / "b",
        weights_out=tmp_path / "b.st",
        progress=False,
    )
    assert resumed is not None and resumed.history == [
        {**h, "train_time_s": r["train_time_s"]}
        for h, r in zip(full.history, resumed.history, strict=True)
    ]
    a, b = load_weights(tmp_path / "a.st"), load_weights(tmp_path / "b.st")
    for k, v in a.model.state_dict().items():
        assert (v == b.model.state_dict()[k]).all(), k
    assert b.info["config_name"] == "tiny" and b.info["train_samples"] == 18
    # A checkpoint of another configuration is refused.
    other = dataclasses.replace(exp, train=dataclasses.replace(exp.train, lr=1e-2))
    with pytest.raises(InputError, match="another configuration"):
        train(
            other,
            data_dir=ds.out_dir,
            run_dir=tmp_path / "b",
            weights_out=tmp_path / "c.st",
            progress=False,
        )


def test_training_reduces_the_loss(tmp_path: Path) -> None:
    ds = _dataset(tmp_path)
    exp = ExperimentConfig(
        name="tiny", model=tiny_config(96), train=TrainConfig(batch_size=6, epochs=4)
    )
    result = train(
        exp, data_dir=ds.out_dir, run_dir=tmp_path / "r", weights_out=tmp_path / "w", progress=False
    )
    assert result is not None
    losses = [h["val_loss"] for h in result.history]
    assert min(losses[1:]) < losses[0]


def test_scores_from_hand_counted_confusion() -> None:
    from explorer.training.evaluate import confusion

    pred = np.array([1, 1, 0, 0, 1, 0], bool)
    target = np.array([1, 0, 1, 0, 1, 0], bool)
    counts = confusion(pred, target)
    assert (counts.tp, counts.fp, counts.fn, counts.tn) == (2, 1, 1, 2)
    s = counts.scores()
    assert s["accuracy"] == pytest.approx(4 / 6) and s["precision"] == pytest.approx(2 / 3)
    assert s["recall"] == pytest.approx(2 / 3) and s["f1"] == pytest.approx(2 / 3)
    assert s["iou"] == pytest.approx(2 / 4)
    masked = confusion(pred, target, np.array([1, 1, 1, 0, 0, 0], bool))
    assert (masked.tp, masked.fp, masked.fn, masked.tn) == (1, 1, 1, 0)


def test_evaluate_model_on_a_tiny_split(tmp_path: Path) -> None:
    from explorer.prediction.weights import save_weights
    from explorer.training.evaluate import PAPER_TABLE_I, evaluate_model
    from tests.prediction_helpers import tiny_model

    ds = _dataset(tmp_path)
    save_weights(tmp_path / "w.st", tiny_model(96))
    table = evaluate_model(tmp_path / "w.st", ds.out_dir, progress=False, with_latency=False)
    assert table.n_samples == 6 and table.n_unknown_cells > 0
    assert all(0.0 <= table.all_cells[k] <= 1.0 for k in ("accuracy", "iou"))
    text = table.format()
    assert f"{PAPER_TABLE_I['f1']:.3f}" in text and "unknown cells" in text
    again = evaluate_model(tmp_path / "w.st", ds.out_dir, progress=False, with_latency=False)
    assert again == table  # seeded dropout masks


def test_model_card_holds_the_measured_figures_and_sha256(tmp_path: Path) -> None:
    import hashlib

    from explorer.prediction.infer import Predictor
    from explorer.training.card import model_card
    from explorer.training.evaluate import evaluate_model
    from explorer.training.latency import inference_benchmark

    ds = _dataset(tmp_path)
    exp = ExperimentConfig(
        name="tiny", model=tiny_config(96), train=TrainConfig(batch_size=9, epochs=1)
    )
    result = train(
        exp, data_dir=ds.out_dir, run_dir=tmp_path / "r", weights_out=tmp_path / "w", progress=False
    )
    assert result is not None
    loaded = load_weights(tmp_path / "w")
    table = evaluate_model(tmp_path / "w", ds.out_dir, progress=False, with_latency=False)
    bench = inference_benchmark(predictor=Predictor(loaded.model), n_frontiers=2, repeats=1)
    text = model_card(
        tmp_path / "w",
        info=loaded.info,
        model_config=dataclasses.asdict(loaded.config),
        table=table,
        bench=bench,
        data_dir=ds.out_dir,
        dataset_config=read_manifest(ds.out_dir)["config"],
        split="test",
    )
    assert hashlib.sha256((tmp_path / "w").read_bytes()).hexdigest() in text
    assert table.format() in text and "| train | 3 | 18 | 17,653 |" in text
