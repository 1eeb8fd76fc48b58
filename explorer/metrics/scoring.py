"""The information metrics of docs/method.md section 5: beam-level functions, viewpoint scoring.

Pure functions of arrays. :class:`MapLayers` holds everything the metrics read (built once per
decision step), :class:`BeamModel` the camera and FSMI constants, and :func:`evaluate_positions`
scores every (position, yaw) viewpoint of a step in one compiled pass. Which metrics exist,
what each needs and which row of the fused kernel computes it is :mod:`explorer.registry`; a
metric registered there with its own ``beam_kernel`` is computed by
:func:`explorer.metrics.kernels.evaluate_rays_with`, one compiled pass per such metric.

Speed: beam k of yaw ``2*pi*j/n_yaws`` points at ``yaw - fov/2 + (k + 0.5) fov/n`` (see
:func:`explorer.mapping.raycast.beam_angles`). When the full circle holds a whole number N of beam
spacings and the yaw step is a whole number of them (the default camera: N = 360 rays at
(m + 0.5) degrees, 45 per yaw), every yaw's beams are a window of one set of N rays: each ray
is traced once per position and each yaw's value is a circular window sum of ray values.
Otherwise each yaw's beams are cast on their own. Both paths trace with
:func:`explorer.mapping.raycast.traverse`, the traversal that mapping uses.

Beam semantics: cells are those listed by the traversal after the sensor's own cell, out to
``max_range_cells`` or the map edge. Volumetric-style beams (I_v, PI_v, PI_var1, PI_var2) end
at the first cell that is occupied in the map they are cast in, which still counts; FSMI beams
(I_m, PI_m) run to full range. All probabilities entering FSMI (q and o) are clamped to
[1e-6, 1 - 1e-6].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from explorer import registry
from explorer.errors import InputError
from explorer.mapping.raycast import beam_angles
from explorer.metrics import kernels as K
from explorer.registry import BeamMap, MetricSpec

if TYPE_CHECKING:
    from explorer.config import MappingConfig, PlannerConfig, SensorConfig

METRICS: tuple[str, ...] = registry.SHIPPED_METRICS
"""The seven metrics of the paper, in its order (every registered one: ``registry.names()``)."""

_FSMI_SLOTS = (K.S_I_M, K.S_PI_M)  # the rows that read the FSMI feature columns
_VARIANCE_SLOTS = (K.S_PI_VAR1, K.S_PI_VAR2)  # the rows that read Var(M^p)


def _needs_pred_prob(spec: MetricSpec) -> bool:
    """Cast in the prediction map, or (own kernel) reading the prediction."""
    return spec.beam_map is BeamMap.PREDICTION or (
        spec.beam_kernel is not None and spec.needs_prediction
    )


def _needs_pred_var(spec: MetricSpec) -> bool:
    return spec.kernel_slot in _VARIANCE_SLOTS or (
        spec.beam_kernel is not None and spec.needs_prediction
    )


def _needs_fsmi_columns(spec: MetricSpec) -> bool:
    """The FSMI columns cost two logs per cell: only for FSMI rows and own kernels."""
    return spec.kernel_slot in _FSMI_SLOTS or spec.beam_kernel is not None


def kl_term(delta: float, r: float) -> float:
    """f(delta, r) of docs/method.md section 5 (= KL(Bern(p') || Bern(p)), p = r/(1+r))."""
    return float(K.kl_term(float(delta), float(r)))


def uniform_fsmi_beam(
    q: np.ndarray, o: np.ndarray, delta_occ: float, delta_free: float, H: int
) -> float:
    """Uniform FSMI of one beam through cells 1..n (docs/method.md section 5).

    q: (n,) termination probabilities (o for I_m, o^p for PI_m); o: (n,) current-map
    probabilities, both in beam order. The no-hit event P(e_{n+1}) is included.
    """
    q_arr = np.ascontiguousarray(q, dtype=np.float64)
    o_arr = np.ascontiguousarray(o, dtype=np.float64)
    if q_arr.ndim != 1 or q_arr.shape != o_arr.shape:
        raise ValueError(f"q and o must be 1-D of equal length, got {q_arr.shape}, {o_arr.shape}")
    if H < 0:
        raise ValueError(f"H must be >= 0, got {H}")
    return float(K.fsmi_beam_kernel(q_arr, o_arr, float(delta_occ), float(delta_free), int(H)))


def _first_stop_end(stop: np.ndarray) -> int:
    """Number of cells a beam keeps: up to and including the first stop cell."""
    hits = np.flatnonzero(np.asarray(stop, dtype=bool))
    return int(hits[0]) + 1 if hits.size else int(np.asarray(stop).shape[0])


def volumetric_beam(unknown: np.ndarray, stop: np.ndarray) -> int:
    """Unknown cells of a beam up to and including the first cell marked in ``stop``."""
    unknown = np.asarray(unknown, dtype=bool)
    return int(np.count_nonzero(unknown[: _first_stop_end(stop)]))


def variance_beam(var: np.ndarray, stop: np.ndarray) -> float:
    """Sum of ``var`` over a beam up to and including the first cell marked in ``stop``."""
    var = np.asarray(var, dtype=np.float64)
    return float(np.sum(var[: _first_stop_end(stop)]))


@dataclass(frozen=True, eq=False)
class MapLayers:
    """Everything the metrics read, built once per decision step. All arrays (H, W)."""

    prob: np.ndarray  # float64 current-map occupancy probability o (0.5 where unknown)
    unknown: np.ndarray  # bool, never observed
    occupied: np.ndarray  # bool, observed and p > 0.5: ends volumetric beams in the current map
    pred_prob: np.ndarray | None = None  # float64 prediction map o^p (= prob outside areas)
    pred_var: np.ndarray | None = None  # float64 Var(M^p), 0 outside predicted areas

    def __post_init__(self) -> None:
        shape = np.shape(self.prob)
        for name in ("unknown", "occupied", "pred_prob", "pred_var"):
            value = getattr(self, name)
            if value is not None and np.shape(value) != shape:
                raise ValueError(f"MapLayers.{name} has shape {np.shape(value)}, prob {shape}")
        if len(shape) != 2:
            raise ValueError(f"MapLayers.prob must be 2-D, got shape {shape}")

    @staticmethod
    def from_map(
        log_odds: np.ndarray,
        observed: np.ndarray,
        pred_prob: np.ndarray | None = None,
        pred_var: np.ndarray | None = None,
    ) -> MapLayers:
        """Layers of an occupancy map: log_odds (H, W) float, observed (H, W) bool."""
        log_odds = np.asarray(log_odds, dtype=np.float64)
        observed = np.asarray(observed, dtype=bool)
        prob = np.where(observed, 1.0 / (1.0 + np.exp(-log_odds)), 0.5)
        return MapLayers(
            prob=prob,
            unknown=~observed,
            occupied=observed & (log_odds > 0.0),
            pred_prob=None if pred_prob is None else np.asarray(pred_prob, dtype=np.float64),
            pred_var=None if pred_var is None else np.asarray(pred_var, dtype=np.float64),
        )


@dataclass(frozen=True)
class BeamModel:
    """The camera as the metrics see it, and the FSMI constants (defaults: the method's)."""

    fov_rad: float = math.pi / 2
    """Horizontal field of view."""
    n_beams: int = 90
    """Beams per viewpoint."""
    max_range_cells: float = 50.0
    """Beam length in cells (5 m at 0.1 m)."""
    n_yaws: int = 8
    """Yaws 2*pi*j/n_yaws tried at each position."""
    delta_occ: float = 0.7 / 0.3
    """Odds factor of a hit (the mapping's)."""
    delta_free: float = 0.4 / 0.6
    """Odds factor of a pass-through (the mapping's)."""
    half_window: int = 1
    """H of the uniform FSMI window."""

    def __post_init__(self) -> None:
        if not (0.0 < self.fov_rad <= 2.0 * math.pi):
            raise InputError(f"BeamModel.fov_rad must lie in (0, 2*pi], got {self.fov_rad!r}")
        for name in ("n_beams", "n_yaws"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"BeamModel.{name} must be >= 1, got {getattr(self, name)!r}")
        if not self.max_range_cells > 0:
            raise InputError(f"BeamModel.max_range_cells must be > 0, got {self.max_range_cells}")
        if self.half_window < 0:
            raise InputError(f"BeamModel.half_window must be >= 0, got {self.half_window!r}")

    @staticmethod
    def from_config(
        sensor: SensorConfig, mapping: MappingConfig, planner: PlannerConfig
    ) -> BeamModel:
        """The model of a run's camera, map resolution, yaws and FSMI window."""
        return BeamModel(
            fov_rad=sensor.fov_rad,
            n_beams=sensor.n_beams,
            max_range_cells=sensor.max_range_m / mapping.resolution_m,
            n_yaws=planner.n_yaws,
            delta_occ=mapping.delta_occ,
            delta_free=mapping.delta_free,
            half_window=planner.fsmi_half_window,
        )

    @property
    def yaws_rad(self) -> np.ndarray:
        """(n_yaws,) float64, yaw j = 2*pi*j/n_yaws."""
        return 2.0 * math.pi * np.arange(self.n_yaws) / self.n_yaws

    @property
    def reuse_rays(self) -> bool:
        """Whether every yaw's beams are a window of one circle of rays (see module doc)."""
        return _circle_rays(self) is not None


def _circle_rays(model: BeamModel) -> int | None:
    """N, the rays of the full circle, when the window reuse applies; else None."""
    spacing = model.fov_rad / model.n_beams
    n_circle = round(2.0 * math.pi / spacing)
    if abs(n_circle * spacing - 2.0 * math.pi) > 1e-9 or n_circle % model.n_yaws:
        return None
    return int(n_circle)


@dataclass(frozen=True, eq=False)
class RayPlan:
    """Directions of the rays to trace at every position, and each yaw's beams among them."""

    angles_rad: np.ndarray  # (R,) float64
    windows: np.ndarray  # (n_yaws, n_beams) int64 indices into angles_rad, beam order
    reused: bool


def ray_plan(model: BeamModel, *, reuse: bool = True) -> RayPlan:
    """The rays one position needs: N circle rays (reuse) or n_yaws * n_beams beams."""
    n_circle = _circle_rays(model) if reuse else None
    if n_circle is None:
        angles = np.concatenate(
            [beam_angles(float(y), model.fov_rad, model.n_beams) for y in model.yaws_rad]
        )
        windows = np.arange(model.n_yaws * model.n_beams, dtype=np.int64)
        return RayPlan(angles, windows.reshape(model.n_yaws, model.n_beams), False)
    first = beam_angles(0.0, model.fov_rad, model.n_beams)[0]
    angles = first + np.arange(n_circle) * (model.fov_rad / model.n_beams)
    step = n_circle // model.n_yaws
    starts = np.arange(model.n_yaws, dtype=np.int64)[:, None] * step
    windows = (starts + np.arange(model.n_beams, dtype=np.int64)[None, :]) % n_circle
    return RayPlan(angles, windows, True)


def _specs(layers: MapLayers, metrics: Sequence[str]) -> list[MetricSpec]:
    """The registry entries of ``metrics``; ValueError for an unknown one or a missing layer."""
    specs = []
    for name in metrics:
        if name not in registry.names():
            raise ValueError(f"unknown metric {name!r}; choose from {', '.join(registry.names())}")
        spec = registry.get(name)
        if _needs_pred_prob(spec) and layers.pred_prob is None:
            raise ValueError(f"metric {name} needs MapLayers.pred_prob (a prediction map)")
        if _needs_pred_var(spec) and layers.pred_var is None:
            raise ValueError(f"metric {name} needs MapLayers.pred_var (a variance map)")
        specs.append(spec)
    return specs


def _feature_table(layers: MapLayers, model: BeamModel, specs: Sequence[MetricSpec]) -> np.ndarray:
    """(H*W, N_FEATURES) float64 per-cell inputs of the kernels (columns: see kernels.F_*)."""
    feat = np.zeros((layers.prob.size, K.N_FEATURES))
    feat[:, K.F_UNKNOWN] = layers.unknown.ravel()
    feat[:, K.F_STOP_CUR] = layers.occupied.ravel()
    if layers.pred_prob is not None:
        feat[:, K.F_STOP_PRED] = layers.pred_prob.ravel() > 0.5
        feat[:, K.F_Q_PRED] = np.clip(layers.pred_prob.ravel(), K.P_CLAMP, 1.0 - K.P_CLAMP)
    if layers.pred_var is not None:
        feat[:, K.F_VAR] = layers.pred_var.ravel()
    if any(_needs_fsmi_columns(spec) for spec in specs):
        feat[:, K.F_Q_CUR], feat[:, K.F_OCC], feat[:, K.F_FREE] = _fsmi_terms(layers, model)
    return feat


def _fsmi_terms(layers: MapLayers, model: BeamModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H*W,) float64 each: the clamped o, f(delta_occ, r) and f(delta_free, r) of every cell."""
    o = np.clip(layers.prob.ravel(), K.P_CLAMP, 1.0 - K.P_CLAMP)
    r = o / (1.0 - o)
    occ, free = (
        np.log((r + 1.0) / (r + 1.0 / delta)) - np.log(delta) / (r * delta + 1.0)
        for delta in (model.delta_occ, model.delta_free)
    )
    return o, occ, free


def _fsmi_table(layers: MapLayers, model: BeamModel, slot: int) -> np.ndarray:
    """(H*W*T_STRIDE,) float64, the flat per-cell table of :func:`K.evaluate_fsmi_rays`.

    The values of the feature table's F_OCC, F_FREE and F_Q_CUR (I_m) or F_Q_PRED (PI_m)
    columns, from the same expressions.
    """
    o, occ, free = _fsmi_terms(layers, model)
    tab = np.empty((o.shape[0], K.T_STRIDE))
    tab[:, K.T_OCC] = occ
    tab[:, K.T_FREE] = free
    if slot == K.S_I_M:
        tab[:, K.T_Q] = o
    else:
        assert layers.pred_prob is not None
        tab[:, K.T_Q] = np.clip(layers.pred_prob.ravel(), K.P_CLAMP, 1.0 - K.P_CLAMP)
    return tab.reshape(-1)


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Viewpoint values and the work done to get them."""

    values: dict[str, np.ndarray]  # metric -> (P, n_yaws) float64
    cell_visits: int  # cells listed by traversal after the sensor's cell, over traced rays
    rays_traced: int
    reused: bool  # whether one circle of rays served every yaw


def evaluate_positions_counted(
    layers: MapLayers,
    positions_uv: np.ndarray,
    metrics: Sequence[str],
    model: BeamModel,
    *,
    reuse: bool = True,
    paired: bool = True,
) -> Evaluation:
    """:func:`evaluate_positions` with counters; ``reuse=False`` forces per-yaw casting.

    The counters are those of the fused pass of the shipped metrics. ``paired=False`` keeps
    I_m or PI_m alone on the general kernel instead of their own one
    (:func:`K.evaluate_fsmi_rays`; the same values bit for bit, tests compare them).
    """
    specs = _specs(layers, metrics)
    positions = np.ascontiguousarray(positions_uv, dtype=np.float64).reshape(-1, 2)
    n_pos = positions.shape[0]
    values: dict[str, np.ndarray] = {}
    fused = [s for s in specs if s.kernel_slot is not None]
    own = [(s, s.beam_kernel) for s in specs if s.beam_kernel is not None]
    visits = 0
    rays = 0
    plan = ray_plan(model, reuse=reuse)
    if (fused or own) and n_pos:
        slots = [spec.kernel_slot for spec in fused]
        # One FSMI metric alone (an I_m or PI_m run): the kernel of that metric alone, on its
        # own compact table, the same values bit for bit.
        fsmi_alone = paired and slots in ([K.S_I_M], [K.S_PI_M])
        feat = np.zeros((0, K.N_FEATURES))
        if own or not fsmi_alone:
            feat = _feature_table(layers, model, [*fused, *(spec for spec, _ in own)])
        height, width = layers.prob.shape
        dir_u, dir_v = np.cos(plan.angles_rad), np.sin(plan.angles_rad)
        max_t = float(model.max_range_cells)
        if fused:
            want = np.zeros(K.N_SLOTS, dtype=np.bool_)
            for spec in fused:
                want[spec.kernel_slot] = True
            out = np.zeros((K.N_SLOTS, n_pos, model.n_yaws))
            if fsmi_alone:
                assert slots[0] is not None
                visits = int(
                    K.evaluate_fsmi_rays(
                        _fsmi_table(layers, model, slots[0]), height, width, positions, dir_u,
                        dir_v, max_t, plan.windows, int(model.half_window), out[slots[0]],
                    )
                )  # fmt: skip
            else:
                visits = int(
                    K.evaluate_rays(
                        feat, height, width, positions, dir_u, dir_v, max_t, plan.windows,
                        want, int(model.half_window), out,
                    )
                )  # fmt: skip
            rays = n_pos * plan.angles_rad.shape[0]
            for spec in fused:
                values[spec.name] = out[spec.kernel_slot].copy()
        for spec, beam_kernel in own:
            own_out = np.zeros((n_pos, model.n_yaws))
            K.evaluate_rays_with(
                beam_kernel,
                feat,
                height,
                width,
                positions,
                dir_u,
                dir_v,
                max_t,
                plan.windows,
                _stop_column(spec),
                own_out,
            )
            values[spec.name] = own_out
    for spec in specs:
        name = spec.name
        if spec.beam_map is BeamMap.NONE:
            values[name] = np.ones((n_pos, model.n_yaws))
        elif name not in values:
            values[name] = np.zeros((n_pos, model.n_yaws))
    return Evaluation(values=values, cell_visits=visits, rays_traced=rays, reused=plan.reused)


def _stop_column(spec: MetricSpec) -> int:
    """The feature column that ends the metric's beams, or -1 (beams run to full range)."""
    if not spec.stops_at_first_occupied:
        return -1
    return K.F_STOP_PRED if spec.beam_map is BeamMap.PREDICTION else K.F_STOP_CUR


def evaluate_positions(
    layers: MapLayers, positions_uv: np.ndarray, metrics: Sequence[str], model: BeamModel
) -> dict[str, np.ndarray]:
    """Value of every viewpoint (position p, yaw j = 2*pi*j/n_yaws) under each metric.

    positions_uv: (P, 2) float64 continuous cell coordinates (u = column axis, v = row axis,
    see :mod:`explorer.mapping.grid`). Returns metric -> (P, n_yaws) float64. PI_v, PI_var2 and
    PI_m need ``layers.pred_prob``, PI_var1 and PI_var2 ``layers.pred_var`` (a registered metric
    with its own kernel that needs the prediction: both); else ValueError.
    """
    return evaluate_positions_counted(layers, positions_uv, metrics, model).values
