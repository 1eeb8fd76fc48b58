"""The prediction map and the PI_* metrics: the invariants of issue 5, without a network."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from explorer.mapping.raycast import beam_angles, traverse_py
from explorer.metrics import BeamModel, MapLayers, evaluate_positions
from explorer.metrics.prediction_map import prediction_layers
from explorer.records import PredictionSet
from explorer.world.floorplan import load_plan
from explorer.world.raster import rasterize

PLAN = Path(__file__).parent / "data" / "0004d52d1aeeb8ae6de39d6bd993e992.json"
MODEL = BeamModel()


def _partial_map(truth_occ: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A current map that agrees with the truth where known: (log_odds float32, observed)."""
    log_odds = np.where(truth_occ, 2.0, -2.0).astype(np.float32)
    return np.where(known, log_odds, 0.0).astype(np.float32), known.copy()


def _whole_map_patches(values: np.ndarray, var: np.ndarray, area: int = 80) -> PredictionSet:
    """Tile the map with area x area patches (the last ones overlap the map edge)."""
    h, w = values.shape
    offsets, means, vars_ = [], [], []
    for i0 in range(0, h, area):
        for j0 in range(0, w, area):
            m = np.full((area, area), 0.5, np.float32)
            v = np.zeros((area, area), np.float32)
            sub = values[i0 : i0 + area, j0 : j0 + area]
            m[: sub.shape[0], : sub.shape[1]] = sub
            v[: sub.shape[0], : sub.shape[1]] = var[i0 : i0 + area, j0 : j0 + area]
            offsets.append((i0, j0))
            means.append(m)
            vars_.append(v)
    return PredictionSet(np.array(offsets, np.int32), np.array(means), np.array(vars_))


@pytest.fixture(scope="module")
def scene():
    truth = rasterize(load_plan(PLAN))
    occ = truth.occupied
    h, w = occ.shape
    known = np.zeros((h, w), bool)
    known[: h // 2, :] = True  # the lower half of the house is mapped
    log_odds, observed = _partial_map(occ, known)
    free_known = np.argwhere(known & ~occ)
    rng = np.random.default_rng(0)
    cells = free_known[rng.choice(len(free_known), 12, replace=False)]
    positions = cells[:, ::-1].astype(np.float64) + 0.5  # (u, v) cell centres
    return occ, log_odds, observed, positions


def test_prediction_layers_average_overlaps_and_clip() -> None:
    prob = np.full((10, 10), 0.5)
    unknown = np.ones((10, 10), bool)
    unknown[0, 0] = False
    prob[0, 0] = 0.2
    pred = PredictionSet(
        offsets_ij=np.array([[-2, -2], [0, 0]], np.int32),
        mean=np.stack([np.full((4, 4), 0.9), np.full((4, 4), 0.1)]).astype(np.float32),
        variance=np.stack([np.full((4, 4), 0.2), np.full((4, 4), 0.0)]).astype(np.float32),
    )
    pp, pv = prediction_layers(prob, unknown, pred)
    assert pp[0, 0] == 0.2 and pv[0, 0] == 0.0  # known cells keep the map's value
    assert pp[1, 1] == pytest.approx(0.5) and pv[1, 1] == pytest.approx(0.1)  # both areas
    assert pp[3, 3] == pytest.approx(0.1) and pv[3, 3] == 0.0  # second area only
    assert pp[5, 5] == 0.5 and pv[5, 5] == 0.0  # outside every area


def test_half_prediction_gives_the_current_map_metrics(scene) -> None:
    occ, log_odds, observed, positions = scene
    half = np.full(occ.shape, 0.5, np.float32)
    pred = _whole_map_patches(half, np.zeros(occ.shape, np.float32))
    base = MapLayers.from_map(log_odds, observed)
    pp, pv = prediction_layers(base.prob, base.unknown, pred)
    layers = MapLayers.from_map(log_odds, observed, pp, pv)
    out = evaluate_positions(layers, positions, ["I_v", "I_m", "PI_v", "PI_m"], MODEL)
    assert out["I_v"].max() > 0 and out["I_m"].max() > 0
    np.testing.assert_array_equal(out["PI_v"], out["I_v"])
    np.testing.assert_allclose(out["PI_m"], out["I_m"], rtol=0, atol=1e-12)


def test_true_prediction_sees_what_the_geometry_allows(scene) -> None:
    occ, log_odds, observed, positions = scene
    pred = _whole_map_patches(occ.astype(np.float32), np.zeros(occ.shape, np.float32))
    base = MapLayers.from_map(log_odds, observed)
    pp, pv = prediction_layers(base.prob, base.unknown, pred)
    layers = MapLayers.from_map(log_odds, observed, pp, pv)
    out = evaluate_positions(layers, positions, ["PI_v", "PI_var1", "PI_var2"], MODEL)
    assert (out["PI_var1"] == 0).all() and (out["PI_var2"] == 0).all()
    # Expected: beams cast against the true walls, counting cells unknown in the map.
    unknown = ~observed
    expected = np.zeros((len(positions), MODEL.n_yaws))
    for p, (u, v) in enumerate(positions):
        for y in range(MODEL.n_yaws):
            yaw = 2 * math.pi * y / MODEL.n_yaws
            for a in beam_angles(yaw, MODEL.fov_rad, MODEL.n_beams):
                for i, j in traverse_py(u, v, a, MODEL.max_range_cells, occ.shape)[1:]:
                    expected[p, y] += unknown[i, j]
                    if occ[i, j]:
                        break
    assert expected.max() > 0
    np.testing.assert_array_equal(out["PI_v"], expected)


def test_pi_m_is_never_negative(scene) -> None:
    occ, log_odds, observed, positions = scene
    rng = np.random.default_rng(1)
    for _ in range(3):
        mean = rng.uniform(0, 1, occ.shape).astype(np.float32)
        var = rng.uniform(0, 0.25, occ.shape).astype(np.float32)
        base = MapLayers.from_map(log_odds, observed)
        pp, pv = prediction_layers(base.prob, base.unknown, _whole_map_patches(mean, var))
        out = evaluate_positions(
            MapLayers.from_map(log_odds, observed, pp, pv), positions, ["PI_m"], MODEL
        )
        assert (out["PI_m"] >= 0).all()
