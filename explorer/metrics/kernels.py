"""Compiled kernels behind :mod:`explorer.metrics` (numba, serial, ``nogil``).

Everything here works on flat arrays; :mod:`explorer.metrics` owns the public API, the input
checks and the layout of the per-cell feature table. The kernels run on one core: a run gets
its parallelism from processes (docs/method.md section 9), and ``nogil`` lets a caller use
threads.

Uniform FSMI of one beam (docs/method.md section 5) in O(n) with the prefix sums
``D_j = sum_{m<=j} C_m``:
``MI = 1/(2H+1) * sum_{k=1}^{n+1} P(e_k) * (D(k+H) - D(k-H-1))``, where D is extended by
``D(j) = 0`` for ``j <= 0`` and ``D(j) = D_{n+1} + (j-n-1) C_{n+1}`` for ``j > n+1`` (that is
``C_m = 0`` for ``m <= 0`` and ``C_m = C_{n+1}`` for ``m > n+1``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba as nb
import numpy as np

from explorer.mapping.raycast import max_cells, traverse, traverse_pair

P_CLAMP = 1e-6
"""Probabilities entering FSMI are clamped to [P_CLAMP, 1 - P_CLAMP]."""

# Columns of the per-cell feature table (one row of 8 float64 = one cache line per cell).
F_UNKNOWN = 0  # 1.0 where the current map has never observed the cell
F_STOP_CUR = 1  # 1.0 where the cell ends a volumetric beam in the current map
F_STOP_PRED = 2  # 1.0 where the cell ends a volumetric beam in the prediction map
F_VAR = 3  # Var(M^p), 0 outside predicted areas
F_Q_CUR = 4  # clamped o: termination probability of I_m
F_Q_PRED = 5  # clamped o^p: termination probability of PI_m
F_OCC = 6  # f(delta_occ, r) with r from the current map's clamped o
F_FREE = 7  # f(delta_free, r) with r from the current map's clamped o
N_FEATURES = 8

# Rows of the per-ray / per-viewpoint value arrays.
S_I_V = 0
S_PI_V = 1
S_PI_VAR1 = 2
S_PI_VAR2 = 3
S_I_M = 4
S_PI_M = 5
N_SLOTS = 6


@nb.njit(cache=True, nogil=True)
def kl_term(delta: float, r: float) -> float:
    """f(delta, r) = log((r + 1) / (r + 1/delta)) - log(delta) / (r*delta + 1)."""
    return math.log((r + 1.0) / (r + 1.0 / delta)) - math.log(delta) / (r * delta + 1.0)


@nb.njit(cache=True, nogil=True)
def _prefix_ext(d: np.ndarray, n: int, c_last: float, j: int) -> float:
    """D(j) of the extended C sequence; d[0..n+1] holds D_0..D_{n+1}."""
    if j <= 0:
        return 0.0
    if j <= n + 1:
        return d[j]
    return d[n + 1] + (j - n - 1) * c_last


@nb.njit(cache=True, nogil=True)
def window_mi(p: np.ndarray, d: np.ndarray, n: int, c_last: float, half_window: int) -> float:
    """MI from p[1..n+1] = P(e_k) and d[0..n+1] = D_j (C_{n+1} = c_last)."""
    total = 0.0
    for k in range(1, n + 2):
        hi = _prefix_ext(d, n, c_last, k + half_window)
        lo = _prefix_ext(d, n, c_last, k - half_window - 1)
        total += p[k] * (hi - lo)
    return total / (2 * half_window + 1)


@nb.njit(cache=True, nogil=True)
def fsmi_beam_kernel(
    q: np.ndarray, o: np.ndarray, delta_occ: float, delta_free: float, half_window: int
) -> float:
    """Uniform FSMI of one beam; q, o: (n,) float64 in beam order (clamped here)."""
    n = q.shape[0]
    p = np.empty(n + 2)
    d = np.empty(n + 2)
    d[0] = 0.0
    survive = 1.0  # prod_{i<k} (1 - q_i)
    free_sum = 0.0  # sum_{s<k} f(delta_free, r_s)
    for k in range(1, n + 1):
        qk = min(max(q[k - 1], P_CLAMP), 1.0 - P_CLAMP)
        ok = min(max(o[k - 1], P_CLAMP), 1.0 - P_CLAMP)
        r = ok / (1.0 - ok)
        p[k] = qk * survive
        survive *= 1.0 - qk
        d[k] = d[k - 1] + kl_term(delta_occ, r) + free_sum
        free_sum += kl_term(delta_free, r)
    p[n + 1] = survive
    d[n + 1] = d[n] + free_sum
    return window_mi(p, d, n, free_sum, half_window)


@nb.njit(cache=True, nogil=True)
def evaluate_rays(
    feat: np.ndarray,
    height: int,
    width: int,
    positions_uv: np.ndarray,
    dir_u: np.ndarray,
    dir_v: np.ndarray,
    max_t: float,
    windows: np.ndarray,
    want: np.ndarray,
    half_window: int,
    out: np.ndarray,
) -> int:
    """Trace every ray once per position, then sum each yaw's window of ray values.

    feat: (height*width, N_FEATURES) float64; positions_uv: (P, 2); dir_u, dir_v: (R,) unit
    ray directions; windows: (n_yaws, n_beams) int64 ray indices of each yaw's beams;
    want: (N_SLOTS,) bool, the metrics to compute; out: (N_SLOTS, P, n_yaws) float64,
    written for wanted slots. Returns the cell visits: cells listed by the traversal after
    the sensor's own cell, summed over traced rays (traversal always runs to full range).
    """
    n_rays = dir_u.shape[0]
    n_yaws, n_beams = windows.shape
    cap = max_cells(max_t)
    cell_i = np.empty(cap, np.int64)
    cell_j = np.empty(cap, np.int64)
    p_cur = np.empty(cap + 2)
    p_pred = np.empty(cap + 2)
    d_buf = np.empty(cap + 2)
    ray_val = np.zeros((N_SLOTS, n_rays))
    vol_cur = want[S_I_V] or want[S_PI_VAR1]
    vol_pred = want[S_PI_V] or want[S_PI_VAR2]
    fsmi_cur = want[S_I_M]
    fsmi_pred = want[S_PI_M]
    fsmi = fsmi_cur or fsmi_pred
    visits = 0
    for pos in range(positions_uv.shape[0]):
        u0 = positions_uv[pos, 0]
        v0 = positions_uv[pos, 1]
        for ray in range(n_rays):
            n_listed = traverse(
                u0, v0, dir_u[ray], dir_v[ray], max_t, height, width, cell_i, cell_j
            )
            n = n_listed - 1 if n_listed > 0 else 0  # beam cells 1..n; index 0 is the sensor
            visits += n
            live_cur = vol_cur
            live_pred = vol_pred
            unk_cur = 0.0
            var_cur = 0.0
            unk_pred = 0.0
            var_pred = 0.0
            surv_cur = 1.0
            surv_pred = 1.0
            free_sum = 0.0
            d_buf[0] = 0.0
            for k in range(1, n + 1):
                idx = cell_i[k] * width + cell_j[k]
                if live_cur:
                    unk_cur += feat[idx, F_UNKNOWN]
                    var_cur += feat[idx, F_VAR]
                    live_cur = feat[idx, F_STOP_CUR] == 0.0
                if live_pred:
                    unk_pred += feat[idx, F_UNKNOWN]
                    var_pred += feat[idx, F_VAR]
                    live_pred = feat[idx, F_STOP_PRED] == 0.0
                if fsmi:
                    d_buf[k] = d_buf[k - 1] + feat[idx, F_OCC] + free_sum
                    free_sum += feat[idx, F_FREE]
                    if fsmi_cur:
                        q = feat[idx, F_Q_CUR]
                        p_cur[k] = q * surv_cur
                        surv_cur *= 1.0 - q
                    if fsmi_pred:
                        q = feat[idx, F_Q_PRED]
                        p_pred[k] = q * surv_pred
                        surv_pred *= 1.0 - q
                elif not (live_cur or live_pred):
                    break  # every volumetric beam has ended; nothing else reads this ray
            ray_val[S_I_V, ray] = unk_cur
            ray_val[S_PI_VAR1, ray] = var_cur
            ray_val[S_PI_V, ray] = unk_pred
            ray_val[S_PI_VAR2, ray] = var_pred
            if fsmi:
                d_buf[n + 1] = d_buf[n] + free_sum
                if fsmi_cur:
                    p_cur[n + 1] = surv_cur
                    ray_val[S_I_M, ray] = window_mi(p_cur, d_buf, n, free_sum, half_window)
                if fsmi_pred:
                    p_pred[n + 1] = surv_pred
                    ray_val[S_PI_M, ray] = window_mi(p_pred, d_buf, n, free_sum, half_window)
        for slot in range(N_SLOTS):
            if not want[slot]:
                continue
            for yaw in range(n_yaws):
                acc = 0.0
                for b in range(n_beams):
                    acc += ray_val[slot, windows[yaw, b]]
                out[slot, pos, yaw] = acc
    return visits


@nb.njit(nogil=True)
def evaluate_rays_with(
    beam_kernel: Callable[[np.ndarray, np.ndarray, int], float],
    feat: np.ndarray,
    height: int,
    width: int,
    positions_uv: np.ndarray,
    dir_u: np.ndarray,
    dir_v: np.ndarray,
    max_t: float,
    windows: np.ndarray,
    stop_col: int,
    out: np.ndarray,
) -> None:
    """One registered metric's values through its own ``beam_kernel(feat, idx, n) -> float``.

    Traces every ray with the same :func:`~explorer.mapping.raycast.traverse` as
    :func:`evaluate_rays`; a beam's cells are those after the sensor's own cell, ending at
    (and including) the first cell whose ``feat[:, stop_col]`` is non-zero when ``stop_col``
    >= 0. Each yaw's value is the sum of its window of ray values; out: (P, n_yaws) float64.
    Numba compiles this once per distinct ``beam_kernel`` (not cached on disk).
    """
    n_rays = dir_u.shape[0]
    n_yaws, n_beams = windows.shape
    cap = 2 * int(math.ceil(max_t)) + 4
    cell_i = np.empty(cap, np.int64)
    cell_j = np.empty(cap, np.int64)
    idx = np.empty(cap, np.int64)
    ray_val = np.zeros(n_rays)
    for pos in range(positions_uv.shape[0]):
        u0 = positions_uv[pos, 0]
        v0 = positions_uv[pos, 1]
        for ray in range(n_rays):
            n_listed = traverse(
                u0, v0, dir_u[ray], dir_v[ray], max_t, height, width, cell_i, cell_j
            )
            n = 0
            for k in range(1, n_listed):
                cell = cell_i[k] * width + cell_j[k]
                idx[n] = cell
                n += 1
                if stop_col >= 0 and feat[cell, stop_col] != 0.0:
                    break
            ray_val[ray] = beam_kernel(feat, idx, n)
        for yaw in range(n_yaws):
            acc = 0.0
            for b in range(n_beams):
                acc += ray_val[windows[yaw, b]]
            out[pos, yaw] = acc


@nb.njit(cache=True, nogil=True, inline="always")
def _window_term(p: np.ndarray, d: np.ndarray, n: int, c_last: float, h: int, k: int) -> float:
    """The k-th term of :func:`window_mi`'s sum."""
    return p[k] * (_prefix_ext(d, n, c_last, k + h) - _prefix_ext(d, n, c_last, k - h - 1))


@nb.njit(cache=True, nogil=True)
def _window_mi_pair(pa, da, na, ca, pb, db, nb_, cb, half_window):  # type: ignore[no-untyped-def]
    """Two :func:`window_mi` calls in one loop: each sum in its own order, chains overlapped."""
    ta = 0.0
    tb = 0.0
    common = min(na, nb_) + 1
    for k in range(1, common + 1):
        ta += _window_term(pa, da, na, ca, half_window, k)
        tb += _window_term(pb, db, nb_, cb, half_window, k)
    for k in range(common + 1, na + 2):
        ta += _window_term(pa, da, na, ca, half_window, k)
    for k in range(common + 1, nb_ + 2):
        tb += _window_term(pb, db, nb_, cb, half_window, k)
    w = 2 * half_window + 1
    return ta / w, tb / w


@nb.njit(cache=True, nogil=True, inline="always")
def _fsmi_cell(feat, idx, q_col, d, free_sum, surv):  # type: ignore[no-untyped-def]
    """One cell of an FSMI beam, as in :func:`evaluate_rays`: (d_k, free_sum, surv, p_k)."""
    d = d + feat[idx, F_OCC] + free_sum
    free_sum += feat[idx, F_FREE]
    q = feat[idx, q_col]
    return d, free_sum, surv * (1.0 - q), q * surv


@nb.njit(cache=True, nogil=True)
def evaluate_fsmi_rays(
    feat: np.ndarray,
    height: int,
    width: int,
    positions_uv: np.ndarray,
    dir_u: np.ndarray,
    dir_v: np.ndarray,
    max_t: float,
    windows: np.ndarray,
    q_col: int,
    half_window: int,
    out: np.ndarray,
) -> int:
    """:func:`evaluate_rays` for one FSMI metric alone (I_m: q_col F_Q_CUR, PI_m: F_Q_PRED).

    out: (P, n_yaws) float64. Bit for bit the values of :func:`evaluate_rays` (a test checks):
    every ray's sums take the same operations in the same order. Rays go two at a time
    (:func:`traverse_pair`, then both rays' prefix sums and survival products in one loop),
    so that the two rays' dependency chains overlap instead of running back to back.
    """
    n_rays = dir_u.shape[0]
    n_yaws, n_beams = windows.shape
    cap = max_cells(max_t)
    cells_a = np.empty(cap, np.int64)
    cells_b = np.empty(cap, np.int64)
    p_a = np.empty(cap + 2)
    p_b = np.empty(cap + 2)
    d_a = np.empty(cap + 2)
    d_b = np.empty(cap + 2)
    ray_val = np.zeros(n_rays)
    visits = 0
    for pos in range(positions_uv.shape[0]):
        u0 = positions_uv[pos, 0]
        v0 = positions_uv[pos, 1]
        for ray_a in range(0, n_rays, 2):
            ray_b = ray_a + 1
            if ray_b < n_rays:
                m_a, m_b = traverse_pair(
                    u0, v0, dir_u[ray_a], dir_v[ray_a], dir_u[ray_b], dir_v[ray_b],
                    max_t, height, width, cells_a, cells_b,
                )  # fmt: skip
            else:
                m_a, m_b = traverse_pair(
                    u0, v0, dir_u[ray_a], dir_v[ray_a], dir_u[ray_a], dir_v[ray_a],
                    max_t, height, width, cells_a, cells_b,
                )  # fmt: skip
                m_b = 0
            n_a = m_a - 1 if m_a > 0 else 0  # beam cells 1..n; index 0 is the sensor
            n_b = m_b - 1 if m_b > 0 else 0
            visits += n_a + n_b
            xa, fa, sa = 0.0, 0.0, 1.0
            xb, fb, sb = 0.0, 0.0, 1.0
            d_a[0] = 0.0
            d_b[0] = 0.0
            common = min(n_a, n_b)
            for k in range(1, common + 1):
                xa, fa, sa, pk = _fsmi_cell(feat, cells_a[k], q_col, xa, fa, sa)
                d_a[k] = xa
                p_a[k] = pk
                xb, fb, sb, pk = _fsmi_cell(feat, cells_b[k], q_col, xb, fb, sb)
                d_b[k] = xb
                p_b[k] = pk
            for k in range(common + 1, n_a + 1):
                xa, fa, sa, pk = _fsmi_cell(feat, cells_a[k], q_col, xa, fa, sa)
                d_a[k] = xa
                p_a[k] = pk
            for k in range(common + 1, n_b + 1):
                xb, fb, sb, pk = _fsmi_cell(feat, cells_b[k], q_col, xb, fb, sb)
                d_b[k] = xb
                p_b[k] = pk
            d_a[n_a + 1] = d_a[n_a] + fa
            p_a[n_a + 1] = sa
            d_b[n_b + 1] = d_b[n_b] + fb
            p_b[n_b + 1] = sb
            va, vb = _window_mi_pair(p_a, d_a, n_a, fa, p_b, d_b, n_b, fb, half_window)
            ray_val[ray_a] = va
            if ray_b < n_rays:
                ray_val[ray_b] = vb
        for yaw in range(n_yaws):
            acc = 0.0
            for b in range(n_beams):
                acc += ray_val[windows[yaw, b]]
            out[pos, yaw] = acc
    return visits
