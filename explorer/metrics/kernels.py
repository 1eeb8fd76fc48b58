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

from explorer.mapping.raycast import _start, max_cells, traverse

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


# The compact per-cell table of :func:`evaluate_fsmi_rays`: three float64 per cell, flat.
T_OCC = 0  # f(delta_occ, r), as F_OCC
T_FREE = 1  # f(delta_free, r), as F_FREE
T_Q = 2  # the termination probability (clamped o for I_m, clamped o^p for PI_m)
T_STRIDE = 3


@nb.njit(cache=True, nogil=True, inline="always")
def _fsmi_update(x, f, s, occ, free, q):  # type: ignore[no-untyped-def]
    """One cell of an FSMI beam, as in :func:`evaluate_rays`: D_k, the free-gain sum up to k,
    the survival product up to k, and P(e_k), from those of cell k-1 and the cell's terms."""
    return x + occ + f, f + free, s * (1.0 - q), q * s


@nb.njit(cache=True, nogil=True, inline="always")
def _dda_step(tu, tv, dtu, dtv, i, j, si, sj, c, cu, cv, uh, uw):  # type: ignore[no-untyped-def]
    """One step of :func:`~explorer.mapping.raycast.traverse`, which also moves the table offset.

    Returns (t, tu, tv, i, j, c, out): the crossing distance the step took, the updated state,
    and whether the step left the grid. Only the coordinate that moved can leave it, and one
    unsigned comparison tests both of its bounds.
    """
    if tu < tv:
        j += sj
        return tu, tu + dtu, tv, i, j, c + cu, nb.uint64(j) >= uw
    i += si
    return tv, tu, tv + dtv, i, j, c + cv, nb.uint64(i) >= uh


@nb.njit(cache=True, nogil=True, inline="always")
def _tail_prefix(buf, lane, off, n, c_last, j):  # type: ignore[no-untyped-def]
    """:func:`_prefix_ext` on the interleaved buffer of :func:`evaluate_fsmi_rays`."""
    if j <= 0:
        return 0.0
    if j <= n + 1:
        return buf[4 * (off + j) + lane + 1]
    return buf[4 * (off + n + 1) + lane + 1] + (j - n - 1) * c_last


@nb.njit(cache=True, nogil=True)
def _window_tail(buf, lane, off, n, x, f, s, total, h):  # type: ignore[no-untyped-def]
    """The window terms k = n-h+1 .. n+1 of one ray (those that read D beyond cell n), added
    in order to ``total``, the sum of terms 1 .. n-h; returns the ray's MI."""
    buf[4 * (off + n + 1) + lane + 1] = x + f  # D_{n+1} = D_n + C_{n+1}
    buf[4 * (off + n + 1) + lane] = s  # P(e_{n+1})
    for k in range(max(1, n - h + 1), n + 2):
        hi = _tail_prefix(buf, lane, off, n, f, k + h)
        lo = _tail_prefix(buf, lane, off, n, f, k - h - 1)
        total += buf[4 * (off + k) + lane] * (hi - lo)
    return total / (2 * h + 1)


@nb.njit(cache=True, nogil=True)
def evaluate_fsmi_rays(
    tab: np.ndarray,
    height: int,
    width: int,
    positions_uv: np.ndarray,
    dir_u: np.ndarray,
    dir_v: np.ndarray,
    max_t: float,
    windows: np.ndarray,
    half_window: int,
    out: np.ndarray,
) -> int:
    """:func:`evaluate_rays` for one FSMI metric alone (I_m or PI_m, by the table's q column).

    tab: (height*width*T_STRIDE,) float64, per cell f(delta_occ, r), f(delta_free, r), q
    (``scoring._fsmi_table``); out: (P, n_yaws) float64. Bit for bit the values and visits of
    :func:`evaluate_rays` (tests check): every ray's sums take the same operations in the same
    order. What differs is where the work goes:

    - the traversal, the prefix sums D, the survival products and the window sum run in one
      loop, two rays in lockstep so that their dependency chains overlap; the window term of
      cell k - H is added as soon as D_k is known (it reads D_k and D_{k-2H-1}), so that no
      pass over stored cells or sums is left but the H + 1 terms that read past the last cell;
    - a traversal step moves a flat table offset and tests only the coordinate it moved, with
      one unsigned comparison; tables and buffers are indexed unsigned (no negative-index
      wraparound code); the three values a cell needs are adjacent in ``tab``;
    - D and P(e_k) of both rays live in one interleaved buffer (slot 4 * (2H+1+k): P_a, D_a,
      P_b, D_b) whose first 2H+1 slots stay zero, so D_j = 0 for j <= 0 needs no test; the
      loop's terms for cells k <= H (window index k - H <= 0, not in the sum) read P = 0
      there: each is a zero (+0.0 or -0.0, D being finite) added to a sum that is still
      +0.0, which leaves it +0.0.
    """
    n_rays = dir_u.shape[0]
    n_yaws, n_beams = windows.shape
    h = half_window
    cap = max_cells(max_t)
    off = 2 * h + 1
    buf = np.zeros(4 * (off + cap + 2))
    ray_val = np.zeros(n_rays)
    uh = nb.uint64(height)
    uw = nb.uint64(width)
    visits = 0
    for pos in range(positions_uv.shape[0]):
        u0 = positions_uv[pos, 0]
        v0 = positions_uv[pos, 1]
        for ray_a in range(0, n_rays, 2):
            ray_b = ray_a + 1 if ray_a + 1 < n_rays else ray_a  # an odd last ray: traced twice
            i_a, j_a, si_a, sj_a, tu_a, tv_a, dtu_a, dtv_a = _start(
                u0, v0, dir_u[ray_a], dir_v[ray_a]
            )
            i_b, j_b, si_b, sj_b, tu_b, tv_b, dtu_b, dtv_b = _start(
                u0, v0, dir_u[ray_b], dir_v[ray_b]
            )
            live_a = not (i_a < 0 or j_a < 0 or i_a >= height or j_a >= width) and cap > 0
            live_b = live_a
            c_a = T_STRIDE * (i_a * width + j_a)  # table offset of the current cell
            c_b = c_a
            cu_a, cv_a = T_STRIDE * sj_a, T_STRIDE * si_a * width  # its moves per u / v step
            cu_b, cv_b = T_STRIDE * sj_b, T_STRIDE * si_b * width
            k_a = 0  # cells listed so far; the sensor's own cell is listed first, not used
            k_b = 0
            x_a, f_a, s_a, t_a = 0.0, 0.0, 1.0, 0.0  # D_k, free-gain sum, survival, window sum
            x_b, f_b, s_b, t_b = 0.0, 0.0, 1.0, 0.0
            if live_a:  # list the sensor's cell and step out of it
                k_a = k_b = 1
                t, tu_a, tv_a, i_a, j_a, c_a, gone = _dda_step(
                    tu_a, tv_a, dtu_a, dtv_a, i_a, j_a, si_a, sj_a, c_a, cu_a, cv_a, uh, uw
                )
                live_a = not (t >= max_t or gone or k_a >= cap)
                t, tu_b, tv_b, i_b, j_b, c_b, gone = _dda_step(
                    tu_b, tv_b, dtu_b, dtv_b, i_b, j_b, si_b, sj_b, c_b, cu_b, cv_b, uh, uw
                )
                live_b = not (t >= max_t or gone or k_b >= cap)
            while live_a and live_b:  # both rays, then the one still live alone
                x_a, f_a, s_a, p = _fsmi_update(
                    x_a,
                    f_a,
                    s_a,
                    tab[nb.uint64(c_a)],
                    tab[nb.uint64(c_a + T_FREE)],
                    tab[nb.uint64(c_a + T_Q)],
                )
                slot = 4 * (off + k_a)
                buf[nb.uint64(slot)] = p
                buf[nb.uint64(slot + 1)] = x_a
                t_a += buf[nb.uint64(slot - 4 * h)] * (x_a - buf[nb.uint64(slot - 4 * off + 1)])
                x_b, f_b, s_b, p = _fsmi_update(
                    x_b,
                    f_b,
                    s_b,
                    tab[nb.uint64(c_b)],
                    tab[nb.uint64(c_b + T_FREE)],
                    tab[nb.uint64(c_b + T_Q)],
                )
                slot = 4 * (off + k_b) + 2
                buf[nb.uint64(slot)] = p
                buf[nb.uint64(slot + 1)] = x_b
                t_b += buf[nb.uint64(slot - 4 * h)] * (x_b - buf[nb.uint64(slot - 4 * off + 1)])
                k_a += 1
                k_b += 1
                t, tu_a, tv_a, i_a, j_a, c_a, gone = _dda_step(
                    tu_a, tv_a, dtu_a, dtv_a, i_a, j_a, si_a, sj_a, c_a, cu_a, cv_a, uh, uw
                )
                live_a = not (t >= max_t or gone or k_a >= cap)
                t, tu_b, tv_b, i_b, j_b, c_b, gone = _dda_step(
                    tu_b, tv_b, dtu_b, dtv_b, i_b, j_b, si_b, sj_b, c_b, cu_b, cv_b, uh, uw
                )
                live_b = not (t >= max_t or gone or k_b >= cap)
            while live_a:
                x_a, f_a, s_a, p = _fsmi_update(
                    x_a,
                    f_a,
                    s_a,
                    tab[nb.uint64(c_a)],
                    tab[nb.uint64(c_a + T_FREE)],
                    tab[nb.uint64(c_a + T_Q)],
                )
                slot = 4 * (off + k_a)
                buf[nb.uint64(slot)] = p
                buf[nb.uint64(slot + 1)] = x_a
                t_a += buf[nb.uint64(slot - 4 * h)] * (x_a - buf[nb.uint64(slot - 4 * off + 1)])
                k_a += 1
                t, tu_a, tv_a, i_a, j_a, c_a, gone = _dda_step(
                    tu_a, tv_a, dtu_a, dtv_a, i_a, j_a, si_a, sj_a, c_a, cu_a, cv_a, uh, uw
                )
                live_a = not (t >= max_t or gone or k_a >= cap)
            while live_b:
                x_b, f_b, s_b, p = _fsmi_update(
                    x_b,
                    f_b,
                    s_b,
                    tab[nb.uint64(c_b)],
                    tab[nb.uint64(c_b + T_FREE)],
                    tab[nb.uint64(c_b + T_Q)],
                )
                slot = 4 * (off + k_b) + 2
                buf[nb.uint64(slot)] = p
                buf[nb.uint64(slot + 1)] = x_b
                t_b += buf[nb.uint64(slot - 4 * h)] * (x_b - buf[nb.uint64(slot - 4 * off + 1)])
                k_b += 1
                t, tu_b, tv_b, i_b, j_b, c_b, gone = _dda_step(
                    tu_b, tv_b, dtu_b, dtv_b, i_b, j_b, si_b, sj_b, c_b, cu_b, cv_b, uh, uw
                )
                live_b = not (t >= max_t or gone or k_b >= cap)
            n_a = k_a - 1 if k_a > 0 else 0  # beam cells 1..n
            n_b = k_b - 1 if k_b > 0 else 0
            ray_val[ray_a] = _window_tail(buf, 0, off, n_a, x_a, f_a, s_a, t_a, h)
            visits += n_a
            if ray_b != ray_a:
                ray_val[ray_b] = _window_tail(buf, 2, off, n_b, x_b, f_b, s_b, t_b, h)
                visits += n_b
        for yaw in range(n_yaws):
            acc = 0.0
            for b in range(n_beams):
                acc += ray_val[windows[yaw, b]]
            out[pos, yaw] = acc
    return visits
