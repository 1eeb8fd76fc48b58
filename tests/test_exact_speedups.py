"""Every speed-up that claims to be exact, against its plain form, bit for bit.

The plain forms stay in the code behind a flag (``combined=False`` for the decoder,
``direct=False`` for the camera; see also tests/test_world.py) so that these comparisons keep
running as the code moves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from explorer.config import PredictionConfig
from explorer.prediction.fast import decode_fast
from explorer.prediction.infer import Predictor, dropout_generator
from tests.prediction_helpers import random_map, tiny_model

ROOT = Path(__file__).resolve().parents[1]


def _decode_both(predictor: Predictor, n_frontiers: int, step: int) -> tuple[torch.Tensor, ...]:
    log_odds, observed = random_map((200, 230), seed=step)
    rng = np.random.default_rng(step)
    centroids = np.stack(
        [rng.uniform(-5, 205, n_frontiers), rng.uniform(-5, 235, n_frontiers)], axis=1
    )
    x = predictor.inputs(log_odds, observed, centroids)
    keeps = predictor.model.draw_keep_masks(dropout_generator(1, step), (10, n_frontiers))
    with torch.no_grad():
        feats = predictor.model.encoder(x)
        plain = decode_fast(predictor.model, feats, keeps, folded=predictor.folded, combined=False)
        fast = decode_fast(predictor.model, feats, keeps, folded=predictor.folded)
    return plain, fast


@pytest.mark.parametrize("input_size", [96, 160])
def test_combined_phase_convolution_is_bit_identical_tiny(input_size: int) -> None:
    predictor = Predictor(tiny_model(input_size, seed=input_size))
    for n_frontiers, step in ((1, 0), (3, 1), (5, 2)):
        plain, fast = _decode_both(predictor, n_frontiers, step)
        assert plain.shape == (10, n_frontiers, 80, 80)
        assert torch.equal(plain, fast)


def test_combined_phase_convolution_is_bit_identical_shipped_model() -> None:
    # oneDNN picks its kernels by channel count: check the shipped widths too.
    predictor = Predictor.load(ROOT / PredictionConfig().weights_path)
    for n_frontiers, step in ((1, 3), (4, 4), (7, 5)):
        plain, fast = _decode_both(predictor, n_frontiers, step)
        assert float(plain.std()) > 0.0
        assert torch.equal(plain, fast)


def _random_layers(seed: int, shape: tuple[int, int]):  # type: ignore[no-untyped-def]
    from explorer.metrics import MapLayers

    rng = np.random.default_rng(seed)
    log_odds = rng.normal(0.0, 2.0, shape).astype(np.float32)
    observed = rng.random(shape) < 0.5
    pred_prob = np.where(observed, 0.5, rng.uniform(0.01, 0.99, shape))
    pred_var = np.where(observed, 0.0, rng.uniform(0.0, 0.2, shape))
    return MapLayers.from_map(log_odds, observed, pred_prob, pred_var)


@pytest.mark.parametrize(
    "camera",
    [
        {},  # the default: one circle of 360 rays reused by every yaw
        {"n_beams": 7, "fov_rad": 1.3, "n_yaws": 3},  # per-yaw casting, an odd ray count
        {"half_window": 3, "max_range_cells": 23.5},
    ],
)
def test_paired_fsmi_kernel_is_bit_identical(camera: dict[str, float]) -> None:
    from explorer.metrics import BeamModel, evaluate_positions_counted

    model = BeamModel(**camera)  # type: ignore[arg-type]
    layers = _random_layers(4, (70, 90))
    rng = np.random.default_rng(5)
    # Inside, at the edge and outside the map (rays that start outside list no cells).
    positions = np.concatenate(
        [rng.uniform([0, 0], [90, 70], (25, 2)), [[0.0, 0.0], [89.99, 69.99], [-3.0, 10.0]]]
    )
    for metric in ("I_m", "PI_m"):
        plain = evaluate_positions_counted(layers, positions, [metric], model, paired=False)
        paired = evaluate_positions_counted(layers, positions, [metric], model)
        assert paired.cell_visits == plain.cell_visits > 0
        values = paired.values[metric]
        assert values.tobytes() == plain.values[metric].tobytes()
        assert float(values.max()) > 0.0


def test_traverse_pair_lists_the_cells_of_two_traversals() -> None:
    from explorer.mapping.raycast import max_cells, traverse, traverse_pair

    rng = np.random.default_rng(6)
    height, width = 40, 55
    n = max_cells(30.0)
    for _ in range(300):
        u0, v0 = rng.uniform(-2, width + 2), rng.uniform(-2, height + 2)
        a, b = rng.uniform(-np.pi, np.pi, 2)
        if rng.random() < 0.1:
            a = float(rng.integers(0, 4)) * np.pi / 2  # axis-aligned rays: one step is 0
        max_t = float(rng.uniform(0.0, 30.0))
        pa, pb = np.empty(n, np.int64), np.empty(n, np.int64)
        na, nb = traverse_pair(
            u0, v0, np.cos(a), np.sin(a), np.cos(b), np.sin(b), max_t, height, width, pa, pb
        )
        for ang, got, count in ((a, pa, na), (b, pb, nb)):
            ci, cj = np.empty(n, np.int64), np.empty(n, np.int64)
            m = traverse(u0, v0, np.cos(ang), np.sin(ang), max_t, height, width, ci, cj)
            assert count == m
            np.testing.assert_array_equal(got[:count], ci[:m] * width + cj[:m])
