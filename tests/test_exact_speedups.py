"""Every speed-up that claims to be exact, against its plain form, bit for bit.

The plain forms stay in the code behind a flag (``combined=False`` for the decoder,
``direct=False`` for the camera; see also tests/test_world.py) so that these comparisons keep
running as the code moves.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from explorer.config import PredictionConfig
from explorer.prediction.fast import decode_fast, encode_fast, max_pool_3x3_s2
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


@pytest.mark.parametrize("shape", [(2, 3, 80, 80), (1, 1, 7, 9), (3, 2, 1, 2), (1, 4, 2, 1)])
def test_separable_max_pool_is_bit_identical(shape: tuple[int, ...]) -> None:
    gen = torch.Generator().manual_seed(sum(shape))
    x = torch.randn(shape, generator=gen)
    x[..., 0, 0] = -1e30  # a border value below every other: padding must not win
    expected = torch.nn.functional.max_pool2d(x, 3, stride=2, padding=1)
    got = max_pool_3x3_s2(x)
    assert got.shape == expected.shape
    assert torch.equal(got, expected)


@pytest.mark.parametrize("which", ["tiny", "shipped"])
def test_encoder_with_separable_pool_is_bit_identical(which: str) -> None:
    if which == "tiny":
        predictor = Predictor(tiny_model(96, seed=4))
    else:
        predictor = Predictor.load(ROOT / PredictionConfig().weights_path)
    log_odds, observed = random_map((200, 230), seed=9)
    centroids = np.array([[10.0, 20.0], [100.0, 115.0], [190.0, 226.0]])
    x = predictor.inputs(log_odds, observed, centroids)
    with torch.no_grad():
        plain = predictor.model.encoder(x)
    fast = encode_fast(predictor.model, x)
    assert len(plain) == len(fast) == 5
    for p, f in zip(plain, fast, strict=True):
        assert torch.equal(p, f)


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


def _both_fsmi_kernels(layers, positions, model) -> None:  # type: ignore[no-untyped-def]
    """I_m and PI_m alone on their own kernel, then on the general one: the same bytes."""
    from explorer.metrics import evaluate_positions_counted

    for metric in ("I_m", "PI_m"):
        plain = evaluate_positions_counted(layers, positions, [metric], model, paired=False)
        alone = evaluate_positions_counted(layers, positions, [metric], model)
        assert alone.cell_visits == plain.cell_visits
        assert alone.values[metric].tobytes() == plain.values[metric].tobytes()


@pytest.fixture(scope="module")
def rollout_map() -> tuple[Any, np.ndarray]:
    """A real mid-exploration map: the 4th decision step of an I_m run on env1."""
    from explorer.config import RunConfig
    from explorer.records import RunStart, StepRecord
    from explorer.rollout import rollout

    config = RunConfig(env_path=str(ROOT / "datasets/environments/env1.json"), method="I_m")
    geometry = None
    steps = 0
    for record in rollout(config):
        if isinstance(record, RunStart):
            geometry = record.geometry
        if isinstance(record, StepRecord) and record.viewpoints.count:
            steps += 1
            if steps == 4:
                break
    assert geometry is not None and steps == 4
    return record, geometry.world_to_uv_array(record.viewpoints.xy_m)


@pytest.mark.parametrize("half_window", [0, 1, 2, 5])
def test_fsmi_kernel_is_bit_identical_on_a_rollout_map(
    rollout_map: tuple[Any, np.ndarray], half_window: int
) -> None:
    """The one-FSMI-metric kernel (fused traversal, prefix sums and windows, compact table)
    against the general kernel on a real map, its kept viewpoints and positions all over it."""
    from explorer.metrics import BeamModel, MapLayers

    record, viewpoints = rollout_map
    observed = record.observed
    rng = np.random.default_rng(half_window)
    # A stand-in prediction in the unknown cells, with some extremes (clamped in FSMI).
    pred_prob = np.where(observed, 0.5, rng.choice([0.0, 1e-9, 0.3, 0.7, 1.0], observed.shape))
    pred_prob = np.where(rng.random(observed.shape) < 0.5, pred_prob, rng.random(observed.shape))
    pred_var = np.where(observed, 0.0, 0.05)
    layers = MapLayers.from_map(record.log_odds, observed, pred_prob, pred_var)
    assert layers.unknown.any() and layers.occupied.any() and (~layers.unknown).any()
    height, width = observed.shape
    positions = np.concatenate(
        [viewpoints, rng.uniform([-1.0, -1.0], [width + 1.0, height + 1.0], (40, 2))]
    )
    model = BeamModel(half_window=half_window)
    _both_fsmi_kernels(layers, positions, model)
    _both_fsmi_kernels(layers, positions, BeamModel(half_window=half_window, n_beams=89))


def test_fsmi_kernel_is_bit_identical_at_edges() -> None:
    """Tiny and one-row maps, positions on cell corners and grid edges, rays along the axes,
    ranges shorter than a cell (beams without cells), odd ray counts, probabilities 0 and 1."""
    from explorer.metrics import BeamModel, MapLayers

    rng = np.random.default_rng(11)
    cameras = [
        {},
        {"max_range_cells": 0.4},
        {"max_range_cells": 1.0},
        {"max_range_cells": 2.5, "half_window": 3},
        {"n_beams": 1, "fov_rad": 0.1, "n_yaws": 4},  # yaw 0 is exactly along +u
        {"n_beams": 3, "fov_rad": 2 * np.pi, "n_yaws": 1},  # three rays, one window
        {"n_beams": 5, "fov_rad": 1.0, "n_yaws": 3, "max_range_cells": 7.0},
    ]
    for shape in ((1, 40), (40, 1), (3, 3), (17, 23)):
        height, width = shape
        log_odds = rng.choice([-40.0, -2.0, 0.0, 0.4, 3.0, 40.0], shape).astype(np.float32)
        observed = rng.random(shape) < 0.6
        pred_prob = np.where(observed, 0.5, rng.choice([0.0, 0.2, 0.9, 1.0], shape))
        layers = MapLayers.from_map(log_odds, observed, pred_prob, np.zeros(shape))
        corners = np.stack(
            np.meshgrid(np.arange(width + 1.0), np.arange(height + 1.0)), axis=-1
        ).reshape(-1, 2)
        inside = rng.uniform([0.0, 0.0], [width, height], (10, 2))
        positions = np.concatenate([corners, inside, [[-0.5, 0.5], [width + 0.1, 0.0]]])
        for camera in cameras:
            _both_fsmi_kernels(layers, positions, BeamModel(**camera))  # type: ignore[arg-type]


def test_fsmi_table_holds_the_feature_columns() -> None:
    """The compact table's values are the feature table's columns, bit for bit."""
    from explorer.metrics import BeamModel, scoring
    from explorer.metrics import kernels as K

    layers = _random_layers(9, (30, 41))
    model = BeamModel()
    specs = scoring._specs(layers, ["I_m", "PI_m"])
    feat = scoring._feature_table(layers, model, specs)
    for slot, q_col in ((K.S_I_M, K.F_Q_CUR), (K.S_PI_M, K.F_Q_PRED)):
        tab = scoring._fsmi_table(layers, model, slot).reshape(-1, K.T_STRIDE)
        for t_col, f_col in ((K.T_OCC, K.F_OCC), (K.T_FREE, K.F_FREE), (K.T_Q, q_col)):
            assert tab[:, t_col].tobytes() == feat[:, f_col].tobytes()
