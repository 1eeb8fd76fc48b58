"""The seven information metrics: closed forms, hand counts, invariants, and path agreement."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from explorer.config import MappingConfig, PlannerConfig, SensorConfig
from explorer.metrics import (
    METRICS,
    BeamModel,
    MapLayers,
    evaluate_positions,
    evaluate_positions_counted,
    kl_term,
    uniform_fsmi_beam,
    variance_beam,
    volumetric_beam,
)
from explorer.metrics.reference import evaluate_positions_ref

D_OCC = 0.7 / 0.3
D_FREE = 0.4 / 0.6


def f(delta: float, r: float) -> float:
    """f(delta, r) of docs/method.md section 5, written out again so that the tests do not lean
    on the implementation."""
    return math.log((r + 1) / (r + 1 / delta)) - math.log(delta) / (r * delta + 1)


def odds(p: float) -> float:
    return p / (1 - p)


def random_layers(rng: np.random.Generator, shape: tuple[int, int]) -> MapLayers:
    """A random map with unknown patches, walls, and a prediction in the unknown cells."""
    observed = rng.random(shape) < 0.6
    log_odds = np.where(observed, rng.normal(-0.5, 1.2, shape), 0.0)
    base = MapLayers.from_map(log_odds, observed)
    pred_prob = np.where(observed, base.prob, rng.choice([0.0, 0.1, 0.5, 0.7, 1.0, 0.3], shape))
    pred_var = np.where(observed, 0.0, rng.uniform(0, 0.25, shape))
    return MapLayers.from_map(log_odds, observed, pred_prob, pred_var)


# --- f(delta, r) -------------------------------------------------------------------------------


@pytest.mark.parametrize("delta", [D_OCC, D_FREE, 0.05, 20.0])
def test_f_is_bernoulli_kl_divergence(delta: float) -> None:
    for r in np.logspace(-5, 5, 41):
        p = r / (1 + r)
        p_new = r * delta / (1 + r * delta)
        kl = p_new * math.log(p_new / p) + (1 - p_new) * math.log((1 - p_new) / (1 - p))
        assert kl_term(delta, r) == pytest.approx(kl, rel=1e-8, abs=1e-13)
        assert kl_term(delta, r) >= 0.0


# --- uniform FSMI on short beams, by hand --------------------------------------------------------


def test_fsmi_empty_beam_is_zero() -> None:
    assert uniform_fsmi_beam(np.zeros(0), np.zeros(0), D_OCC, D_FREE, 1) == 0.0


def test_fsmi_one_cell_by_hand() -> None:
    q1, o1 = 0.6, 0.3
    c1 = f(D_OCC, odds(o1))  # reading ends in cell 1
    c2 = f(D_FREE, odds(o1))  # no hit: cell 1 free
    # H = 1: windows [0, 1, 2] and [1, 2, 3], with C_0 = 0 and C_3 = C_2.
    expected = (q1 * (0 + c1 + c2) + (1 - q1) * (c1 + c2 + c2)) / 3
    assert uniform_fsmi_beam(np.array([q1]), np.array([o1]), D_OCC, D_FREE, 1) == pytest.approx(
        expected, rel=1e-12
    )
    # H = 2: windows [-1..3] and [0..4]: both ends padded.
    expected_h2 = (q1 * (0 + 0 + c1 + c2 + c2) + (1 - q1) * (0 + c1 + c2 + c2 + c2)) / 5
    assert uniform_fsmi_beam(np.array([q1]), np.array([o1]), D_OCC, D_FREE, 2) == pytest.approx(
        expected_h2, rel=1e-12
    )


def test_fsmi_two_cells_by_hand() -> None:
    q = [0.2, 0.9]
    o = [0.8, 0.5]
    c1 = f(D_OCC, odds(o[0]))
    c2 = f(D_FREE, odds(o[0])) + f(D_OCC, odds(o[1]))
    c3 = f(D_FREE, odds(o[0])) + f(D_FREE, odds(o[1]))
    p1 = q[0]
    p2 = (1 - q[0]) * q[1]
    p3 = (1 - q[0]) * (1 - q[1])  # no-hit event
    expected = (p1 * (0 + c1 + c2) + p2 * (c1 + c2 + c3) + p3 * (c2 + c3 + c3)) / 3
    got = uniform_fsmi_beam(np.array(q), np.array(o), D_OCC, D_FREE, 1)
    assert got == pytest.approx(expected, rel=1e-12)
    # H = 0: no window, MI = sum_k P(e_k) C_k.
    got_h0 = uniform_fsmi_beam(np.array(q), np.array(o), D_OCC, D_FREE, 0)
    assert got_h0 == pytest.approx(p1 * c1 + p2 * c2 + p3 * c3, rel=1e-12)


def test_fsmi_three_cells_by_hand() -> None:
    q = [0.6, 0.2, 0.9]
    o = [0.3, 0.8, 0.5]
    ff = [f(D_FREE, odds(x)) for x in o]
    fo = [f(D_OCC, odds(x)) for x in o]
    c1 = fo[0]
    c2 = ff[0] + fo[1]
    c3 = ff[0] + ff[1] + fo[2]
    c4 = ff[0] + ff[1] + ff[2]
    p1 = q[0]
    p2 = (1 - q[0]) * q[1]
    p3 = (1 - q[0]) * (1 - q[1]) * q[2]
    p4 = (1 - q[0]) * (1 - q[1]) * (1 - q[2])
    expected = (p1 * (c1 + c2) + p2 * (c1 + c2 + c3) + p3 * (c2 + c3 + c4) + p4 * (c3 + 2 * c4)) / 3
    got = uniform_fsmi_beam(np.array(q), np.array(o), D_OCC, D_FREE, 1)
    assert got == pytest.approx(expected, rel=1e-12)
    assert p1 + p2 + p3 + p4 == pytest.approx(1.0)


def test_fsmi_clamps_probabilities() -> None:
    clamped = uniform_fsmi_beam(np.array([1e-6, 0.5]), np.array([1 - 1e-6, 1e-6]), D_OCC, D_FREE, 1)
    raw = uniform_fsmi_beam(np.array([0.0, 0.5]), np.array([1.0, 0.0]), D_OCC, D_FREE, 1)
    assert math.isfinite(raw) and raw == pytest.approx(clamped, rel=1e-12)


# --- volumetric and variance beams ---------------------------------------------------------------


def test_volumetric_beam_stops_at_first_stop_cell_which_counts() -> None:
    assert volumetric_beam(np.array([1, 1, 0, 1, 1]), np.array([0, 0, 1, 0, 0])) == 2
    assert volumetric_beam(np.array([0, 1, 1]), np.array([0, 1, 0])) == 1  # stop cell counts
    assert volumetric_beam(np.array([1, 1, 1]), np.array([1, 1, 0])) == 1
    assert volumetric_beam(np.array([1, 0, 1]), np.array([0, 0, 0])) == 2  # full range
    assert volumetric_beam(np.zeros(0, bool), np.zeros(0, bool)) == 0


def test_variance_beam_stops_at_first_stop_cell_which_counts() -> None:
    var = np.array([0.1, 0.2, 0.3, 0.4])
    assert variance_beam(var, np.array([0, 0, 1, 1])) == pytest.approx(0.6)
    assert variance_beam(var, np.array([0, 0, 0, 0])) == pytest.approx(1.0)
    assert variance_beam(var, np.array([1, 0, 0, 0])) == pytest.approx(0.1)


# --- viewpoint level -----------------------------------------------------------------------------

GRID = [  # '#' occupied, '.' free, '?' unknown; row i is v, column j is u
    "###########",
    "#..??.?...#",
    "#.?..?.??.#",
    "#?.?.?.?..#",
    "#??.?.??.?#",
    "#...?#....#",
    "#.?..?..?.#",
    "#..?.?.?..#",
    "###########",
]


def hand_drawn_layers() -> MapLayers:
    chars = np.array([list(row) for row in GRID])
    unknown = chars == "?"
    log_odds = np.where(chars == "#", 2.0, np.where(chars == ".", -2.0, 0.0))
    return MapLayers.from_map(log_odds, ~unknown)


def test_i_v_on_hand_drawn_grid_equals_hand_count() -> None:
    # One beam per yaw along the axes: yaw 0 = +u (columns), pi/2 = +v (rows), pi, 3pi/2.
    model = BeamModel(fov_rad=math.pi / 2, n_beams=1, max_range_cells=4.0, n_yaws=4)
    positions = np.array([[5.5, 4.5], [4.5, 4.5]])  # cells (4, 5) free and (4, 4) unknown
    # From (4, 5): +u ? ? . ? (the wall at 5 cells is out of range) = 3; +v hits # at once = 0;
    # -u ? . ? ? = 3; -v ? ? . # = 2.
    # From (4, 4) (its own unknown cell is excluded): +u . ? ? . = 2; +v ? . . # = 1;
    # -u . ? ? # = 2; -v . . ? # = 1.
    expected = np.array([[3, 0, 3, 2], [2, 1, 2, 1]], np.float64)
    layers = hand_drawn_layers()
    assert model.reuse_rays
    for reuse in (True, False):
        got = evaluate_positions_counted(layers, positions, ["I_v"], model, reuse=reuse)
        np.testing.assert_array_equal(got.values["I_v"], expected)
    np.testing.assert_array_equal(
        evaluate_positions_ref(layers, positions, ["I_v"], model)["I_v"], expected
    )


def test_fully_known_map_has_zero_information() -> None:
    rng = np.random.default_rng(1)
    occupied = rng.random((40, 50)) < 0.2
    prob = occupied.astype(np.float64)  # certain: p in {0, 1}
    layers = MapLayers(
        prob=prob,
        unknown=np.zeros_like(occupied),
        occupied=occupied,
        pred_prob=prob,
        pred_var=np.zeros_like(prob),
    )
    model = BeamModel()
    positions = rng.uniform(0, 50, (20, 2))
    values = evaluate_positions(layers, positions, METRICS, model)
    for name in ("I_v", "PI_v", "PI_var1", "PI_var2"):
        np.testing.assert_array_equal(values[name], 0.0)
    # FSMI clamps p to [1e-6, 1 - 1e-6], so "zero" is bounded by 90 beams x 51 cells x max f.
    f_max = max(f(d, odds(p)) for d in (D_OCC, D_FREE) for p in (1e-6, 1 - 1e-6))
    bound = model.n_beams * 51 * f_max
    assert bound < 1e-2
    for name in ("I_m", "PI_m"):
        assert np.all(values[name] >= 0.0) and np.all(values[name] <= bound)
    np.testing.assert_array_equal(values["I_n"], 1.0)


def test_i_n_is_one_and_shapes() -> None:
    layers = random_layers(np.random.default_rng(2), (20, 30))
    model = BeamModel(n_yaws=8)
    values = evaluate_positions(
        layers, np.array([[3.2, 4.1], [10.5, 7.7], [-3.0, 2.0]]), METRICS, model
    )
    for name in METRICS:
        assert values[name].shape == (3, 8) and values[name].dtype == np.float64
    np.testing.assert_array_equal(values["I_n"], 1.0)
    for name in METRICS[1:]:  # a position outside the map sees nothing
        np.testing.assert_array_equal(values[name][2], 0.0)


MODELS = [
    BeamModel(),  # 360 circle rays, 45 per yaw
    BeamModel(fov_rad=math.pi / 2, n_beams=45, n_yaws=4, half_window=2),  # odd beams, reuse
    BeamModel(fov_rad=1.3, n_beams=37, n_yaws=8, max_range_cells=23.5, half_window=0),  # none
    BeamModel(fov_rad=math.pi / 2, n_beams=45, n_yaws=8),  # 180 rays but 22.5 per yaw: none
]


@pytest.mark.parametrize("model", MODELS)
def test_reuse_fallback_and_reference_agree(model: BeamModel) -> None:
    rng = np.random.default_rng(3)
    layers = random_layers(rng, (45, 60))
    positions = np.concatenate(
        [rng.uniform([0, 0], [60, 45], (14, 2)), [[0.01, 0.02], [59.99, 44.5], [61.0, 3.0]]]
    )
    reused = evaluate_positions_counted(layers, positions, METRICS, model, reuse=True)
    fallback = evaluate_positions_counted(layers, positions, METRICS, model, reuse=False)
    reference = evaluate_positions_ref(layers, positions, METRICS, model)
    assert not fallback.reused
    assert reused.reused == model.reuse_rays
    for name in METRICS:
        np.testing.assert_allclose(reused.values[name], fallback.values[name], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(reused.values[name], reference[name], rtol=1e-9, atol=1e-9)
    if reused.reused:  # each circle ray serves fov/(2 pi) * n_yaws yaws
        per_yaw = model.n_beams * model.n_yaws
        assert reused.rays_traced * per_yaw == fallback.rays_traced * (
            round(2 * math.pi * model.n_beams / model.fov_rad)
        )


def test_default_camera_reuses_one_circle() -> None:
    assert BeamModel().reuse_rays
    from_config = BeamModel.from_config(SensorConfig(), MappingConfig(), PlannerConfig())
    for name, value in dataclasses.asdict(BeamModel()).items():  # p/(1-p) may differ by an ulp
        assert getattr(from_config, name) == pytest.approx(value, rel=1e-15), name
    layers = random_layers(np.random.default_rng(4), (30, 30))
    got = evaluate_positions_counted(layers, np.array([[15.5, 15.2]]), ["I_m"], BeamModel())
    assert got.reused and got.rays_traced == 360
    assert 0 < got.cell_visits <= 360 * 51


def test_prediction_equal_to_current_map_gives_current_metrics() -> None:
    rng = np.random.default_rng(5)
    base = random_layers(rng, (40, 40))
    # Prediction 0.5 in the unknown cells of the areas: the prediction map is the current map.
    area = np.zeros((40, 40), bool)
    area[5:35, 10:30] = True
    pred_prob = np.where(area & base.unknown, 0.5, base.prob)
    np.testing.assert_array_equal(pred_prob, base.prob)
    var = rng.uniform(0, 0.2, (40, 40)) * area
    layers = MapLayers(base.prob, base.unknown, base.occupied, pred_prob, var)
    positions = rng.uniform(0, 40, (25, 2))
    values = evaluate_positions(layers, positions, METRICS, BeamModel())
    np.testing.assert_array_equal(values["PI_m"], values["I_m"])
    np.testing.assert_array_equal(values["PI_v"], values["I_v"])
    np.testing.assert_array_equal(values["PI_var2"], values["PI_var1"])


def test_pi_m_is_never_negative() -> None:
    rng = np.random.default_rng(6)
    for trial in range(3):
        layers = random_layers(rng, (35, 35))
        extreme = rng.choice([0.0, 1e-9, 0.5, 1 - 1e-9, 1.0], (35, 35))
        layers = MapLayers(layers.prob, layers.unknown, layers.occupied, extreme, layers.pred_var)
        values = evaluate_positions(
            layers, rng.uniform(0, 35, (20, 2)), ["PI_m", "I_m"], BeamModel()
        )
        assert np.all(values["PI_m"] >= 0.0) and np.all(np.isfinite(values["PI_m"])), trial
        assert np.all(values["I_m"] >= 0.0)


def test_from_map_layers() -> None:
    log_odds = np.array([[0.0, 1.5, -1.0], [0.0, 0.0, 2.0]], np.float32)
    observed = np.array([[False, True, True], [True, False, True]])
    layers = MapLayers.from_map(log_odds, observed)
    np.testing.assert_array_equal(layers.unknown, ~observed)
    np.testing.assert_array_equal(layers.occupied, [[False, True, False], [False, False, True]])
    assert layers.prob[0, 0] == 0.5 and layers.prob[1, 0] == 0.5
    assert layers.prob[0, 1] == pytest.approx(1 / (1 + math.exp(-1.5)))


def test_prediction_metrics_need_prediction_layers() -> None:
    layers = MapLayers.from_map(np.zeros((5, 5)), np.ones((5, 5), bool))
    positions = np.array([[2.5, 2.5]])
    for name in ("PI_v", "PI_var1", "PI_var2", "PI_m"):
        with pytest.raises(ValueError, match=name):
            evaluate_positions(layers, positions, [name], BeamModel())
    with pytest.raises(ValueError, match="unknown metric"):
        evaluate_positions(layers, positions, ["I_x"], BeamModel())
    with_prob = MapLayers.from_map(
        np.zeros((5, 5)), np.ones((5, 5), bool), pred_prob=np.zeros((5, 5))
    )
    evaluate_positions(with_prob, positions, ["PI_v", "PI_m"], BeamModel())  # no variance needed
