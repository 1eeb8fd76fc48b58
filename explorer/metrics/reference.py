"""Plain numpy reference of :mod:`explorer.metrics`: the check and the benchmark baseline.

No compilation and no reuse: every beam of every yaw is cast on its own, with a numpy
re-statement of the exact grid traversal of :func:`explorer.mapping.raycast.traverse` (same
arithmetic, same tie rule, so the same cells), vectorised over the beams of one position. FSMI
follows docs/method.md section 5 literally: explicit windows over an extended C sequence, no
prefix sums.
Slow by design; only tests and ``explog bench`` call it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from explorer.mapping.raycast import beam_angles, max_cells
from explorer.metrics.scoring import METRICS, BeamModel, MapLayers

P_CLAMP = 1e-6


def f_ref(delta: float, r: np.ndarray | float) -> np.ndarray:
    """f(delta, r) = log((r + 1) / (r + 1/delta)) - log(delta) / (r*delta + 1)."""
    r = np.asarray(r, dtype=np.float64)
    return np.log((r + 1.0) / (r + 1.0 / delta)) - math.log(delta) / (r * delta + 1.0)


def cast_rays(
    u0: float, v0: float, angles_rad: np.ndarray, max_t: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells of each ray from (u0, v0), as :func:`explorer.mapping.raycast.traverse` lists them.

    Returns rows, cols: (R, L) int64 and counts: (R,) int64; ray r owns ``[:counts[r]]``,
    the sensor's own cell first.
    """
    height, width = shape
    du = np.cos(angles_rad)
    dv = np.sin(angles_rad)
    n_rays = du.shape[0]
    cap = max_cells(max_t)
    rows = np.zeros((n_rays, cap), np.int64)
    cols = np.zeros((n_rays, cap), np.int64)
    counts = np.zeros(n_rays, np.int64)
    i0 = math.floor(v0)
    j0 = math.floor(u0)
    if i0 < 0 or j0 < 0 or i0 >= height or j0 >= width:
        return rows, cols, counts
    i = np.full(n_rays, i0, np.int64)
    j = np.full(n_rays, j0, np.int64)
    inf = 1e300
    with np.errstate(divide="ignore", invalid="ignore"):
        step_j = np.sign(du).astype(np.int64)
        step_i = np.sign(dv).astype(np.int64)
        t_max_u = np.where(du > 0, (j0 + 1.0 - u0) / du, np.where(du < 0, (j0 - u0) / du, inf))
        t_max_v = np.where(dv > 0, (i0 + 1.0 - v0) / dv, np.where(dv < 0, (i0 - v0) / dv, inf))
        t_delta_u = np.where(du > 0, 1.0 / du, np.where(du < 0, -1.0 / du, inf))
        t_delta_v = np.where(dv > 0, 1.0 / dv, np.where(dv < 0, -1.0 / dv, inf))
    active = np.ones(n_rays, bool)
    for n in range(cap):
        if not active.any():
            break
        rows[active, n] = i[active]
        cols[active, n] = j[active]
        counts[active] = n + 1
        along_u = t_max_u < t_max_v
        t = np.where(along_u, t_max_u, t_max_v)
        t_max_u = np.where(along_u, t_max_u + t_delta_u, t_max_u)
        t_max_v = np.where(along_u, t_max_v, t_max_v + t_delta_v)
        j = np.where(along_u, j + step_j, j)
        i = np.where(along_u, i, i + step_i)
        outside = (i < 0) | (j < 0) | (i >= height) | (j >= width)
        active &= ~((t >= max_t) | outside)
    return rows, cols, counts


def fsmi_beams_ref(
    q: np.ndarray,
    o: np.ndarray,
    lengths: np.ndarray,
    delta_occ: float,
    delta_free: float,
    half_window: int,
) -> np.ndarray:
    """Uniform FSMI of R beams; q, o: (R, L) in beam order, beam r uses ``[:lengths[r]]``."""
    n_beams, width = q.shape
    n = np.asarray(lengths, np.int64)[:, None]
    k = np.arange(1, width + 1)[None, :]  # cell index 1..L
    inside = k <= n
    q = np.where(inside, np.clip(q, P_CLAMP, 1.0 - P_CLAMP), 0.0)
    o = np.clip(o, P_CLAMP, 1.0 - P_CLAMP)
    r = o / (1.0 - o)
    f_occ = np.where(inside, f_ref(delta_occ, r), 0.0)
    f_free = np.where(inside, f_ref(delta_free, r), 0.0)
    free_before = np.cumsum(f_free, axis=1) - f_free  # sum_{s<m} f(delta_free, r_s)
    c_cells = f_occ + free_before  # C_1..C_L (valid up to n)
    c_last = f_free.sum(axis=1, keepdims=True)  # C_{n+1}
    survive = np.cumprod(np.pad(1.0 - q, ((0, 0), (1, 0)), constant_values=1.0), axis=1)
    survive = survive[:, :-1]  # prod_{i<k} (1 - q_i)
    p_cells = np.where(inside, q * survive, 0.0)  # P(e_1..e_L)
    p_no_hit = np.prod(1.0 - q, axis=1, keepdims=True)  # P(e_{n+1})

    def c_at(m: np.ndarray) -> np.ndarray:
        """C_m of the extended sequence for an (R, L+1) array of indices m."""
        in_cells = (m >= 1) & (m <= n)
        gathered = np.take_along_axis(c_cells, np.clip(m - 1, 0, width - 1), axis=1)
        return np.where(in_cells, gathered, np.where(m > n, c_last, 0.0))

    events = np.broadcast_to(np.arange(1, width + 2)[None, :], (n_beams, width + 1))  # 1..L+1
    p_events = np.where(
        events <= n, np.pad(p_cells, ((0, 0), (0, 1))), np.where(events == n + 1, p_no_hit, 0.0)
    )
    window = sum(c_at(events + d) for d in range(-half_window, half_window + 1))
    return np.asarray((p_events * window).sum(axis=1) / (2 * half_window + 1))


def _first_stop_mask(stop: np.ndarray) -> np.ndarray:
    """Cells up to and including the first stop cell of each row."""
    before = np.cumsum(stop, axis=1) - stop
    return np.asarray(before == 0)


def _position_values(
    layers: MapLayers, u0: float, v0: float, metrics: Sequence[str], model: BeamModel
) -> dict[str, np.ndarray]:
    """metric -> (n_yaws,) values of one position, every yaw's beams cast separately."""
    angles = np.concatenate(
        [beam_angles(float(y), model.fov_rad, model.n_beams) for y in model.yaws_rad]
    )
    rows, cols, counts = cast_rays(u0, v0, angles, model.max_range_cells, layers.prob.shape)
    rows, cols = rows[:, 1:], cols[:, 1:]  # drop the sensor's own cell
    lengths = np.maximum(counts - 1, 0)
    valid = np.arange(rows.shape[1])[None, :] < lengths[:, None]
    unknown = layers.unknown[rows, cols] & valid
    beam: dict[str, np.ndarray] = {}
    keep_cur = _first_stop_mask(layers.occupied[rows, cols] & valid)
    if "I_v" in metrics:
        beam["I_v"] = (unknown & keep_cur).sum(axis=1).astype(np.float64)
    if layers.pred_var is not None and ("PI_var1" in metrics or "PI_var2" in metrics):
        var = np.where(valid, layers.pred_var[rows, cols], 0.0)
        if "PI_var1" in metrics:
            beam["PI_var1"] = (var * keep_cur).sum(axis=1)
    if layers.pred_prob is not None and ("PI_v" in metrics or "PI_var2" in metrics):
        keep_pred = _first_stop_mask((layers.pred_prob[rows, cols] > 0.5) & valid)
        if "PI_v" in metrics:
            beam["PI_v"] = (unknown & keep_pred).sum(axis=1).astype(np.float64)
        if "PI_var2" in metrics:
            beam["PI_var2"] = (var * keep_pred).sum(axis=1)
    o = layers.prob[rows, cols]
    fsmi_args = (lengths, model.delta_occ, model.delta_free, model.half_window)
    if "I_m" in metrics:
        beam["I_m"] = fsmi_beams_ref(o, o, *fsmi_args)
    if "PI_m" in metrics and layers.pred_prob is not None:
        beam["PI_m"] = fsmi_beams_ref(layers.pred_prob[rows, cols], o, *fsmi_args)
    return {m: v.reshape(model.n_yaws, model.n_beams).sum(axis=1) for m, v in beam.items()}


def evaluate_positions_ref(
    layers: MapLayers, positions_uv: np.ndarray, metrics: Sequence[str], model: BeamModel
) -> dict[str, np.ndarray]:
    """Same contract as :func:`explorer.metrics.evaluate_positions`, in plain numpy."""
    for name in metrics:
        if name not in METRICS:
            raise ValueError(f"unknown metric {name!r}")
        if name.startswith("PI_") and (layers.pred_prob is None or layers.pred_var is None):
            raise ValueError(f"metric {name} needs MapLayers.pred_prob and pred_var")
    positions = np.asarray(positions_uv, dtype=np.float64).reshape(-1, 2)
    out = {m: np.zeros((positions.shape[0], model.n_yaws)) for m in metrics}
    for p, (u0, v0) in enumerate(positions):
        values = _position_values(layers, float(u0), float(v0), metrics, model)
        for name in metrics:
            out[name][p] = 1.0 if name == "I_n" else values[name]
    return out
