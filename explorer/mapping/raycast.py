"""Exact grid traversal (Amanatides & Woo 1987), compiled with numba.

Shared by mapping (scan integration) and the information metrics (beam casting), so that
both visit exactly the same cells. Coordinates are continuous cell coordinates
(see :mod:`explorer.mapping.grid`): u along columns, v along rows, one unit per cell.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from explorer.mapping.grid import ray_buffer_len


@nb.njit(cache=True, nogil=True)
def traverse(
    u0: float,
    v0: float,
    du: float,
    dv: float,
    max_t: float,
    height: int,
    width: int,
    out_i: np.ndarray,
    out_j: np.ndarray,
) -> int:
    """Cells crossed by the ray ``(u0, v0) + t (du, dv)`` for ``0 <= t < max_t``.

    (du, dv) must be a unit vector, so t is a distance in cells. The start cell comes first.
    A cell is listed once, in ray order, when the ray enters it at ``t < max_t``; the ray
    ends at the grid edge. Writes rows to ``out_i`` and columns to ``out_j`` and returns how
    many cells were written (at most ``len(out_i)``).
    """
    i = int(math.floor(v0))
    j = int(math.floor(u0))
    if i < 0 or j < 0 or i >= height or j >= width:
        return 0
    cap = out_i.shape[0]
    inf = 1e300
    if du > 0.0:
        step_j = 1
        t_max_u = (j + 1.0 - u0) / du
        t_delta_u = 1.0 / du
    elif du < 0.0:
        step_j = -1
        t_max_u = (j - u0) / du
        t_delta_u = -1.0 / du
    else:
        step_j = 0
        t_max_u = inf
        t_delta_u = inf
    if dv > 0.0:
        step_i = 1
        t_max_v = (i + 1.0 - v0) / dv
        t_delta_v = 1.0 / dv
    elif dv < 0.0:
        step_i = -1
        t_max_v = (i - v0) / dv
        t_delta_v = -1.0 / dv
    else:
        step_i = 0
        t_max_v = inf
        t_delta_v = inf
    n = 0
    while n < cap:
        out_i[n] = i
        out_j[n] = j
        n += 1
        if t_max_u < t_max_v:
            t = t_max_u
            t_max_u += t_delta_u
            j += step_j
        else:
            t = t_max_v
            t_max_v += t_delta_v
            i += step_i
        if t >= max_t or i < 0 or j < 0 or i >= height or j >= width:
            break
    return n


max_cells = nb.njit(cache=True)(ray_buffer_len)
""":func:`explorer.mapping.grid.ray_buffer_len`, callable from compiled kernels."""


def traverse_py(
    u0: float, v0: float, yaw_rad: float, max_t: float, shape: tuple[int, int]
) -> np.ndarray:
    """Convenience wrapper: (n, 2) int array of (row, col) along a ray at angle yaw_rad."""
    buf_i = np.empty(max_cells(max_t), np.int64)
    buf_j = np.empty_like(buf_i)
    n = traverse(
        u0, v0, math.cos(yaw_rad), math.sin(yaw_rad), max_t, shape[0], shape[1], buf_i, buf_j
    )
    return np.stack([buf_i[:n], buf_j[:n]], axis=1)


def beam_angles(yaw_rad: float, fov_rad: float, n_beams: int) -> np.ndarray:
    """Beam k points at ``yaw - fov/2 + (k + 0.5) fov / n``: one beam per equal angular bin.

    With this convention, the beams of the 8 yaws ``2*pi*j/8`` of a 90-degree camera with
    90 beams are exactly 90-beam windows of one set of 360 rays at ``(m + 0.5)`` degrees, so
    metrics trace the full circle once per position and reuse it for every yaw.
    """
    k = np.arange(n_beams, dtype=np.float64)
    return yaw_rad - fov_rad / 2.0 + (k + 0.5) * (fov_rad / n_beams)


@nb.njit(cache=True, nogil=True, inline="always")
def _start(u0: float, v0: float, du: float, dv: float):  # type: ignore[no-untyped-def]
    """Start cell, steps, first crossings and crossing spacings of :func:`traverse`."""
    i = int(math.floor(v0))
    j = int(math.floor(u0))
    inf = 1e300
    if du > 0.0:
        step_j = 1
        t_max_u = (j + 1.0 - u0) / du
        t_delta_u = 1.0 / du
    elif du < 0.0:
        step_j = -1
        t_max_u = (j - u0) / du
        t_delta_u = -1.0 / du
    else:
        step_j = 0
        t_max_u = inf
        t_delta_u = inf
    if dv > 0.0:
        step_i = 1
        t_max_v = (i + 1.0 - v0) / dv
        t_delta_v = 1.0 / dv
    elif dv < 0.0:
        step_i = -1
        t_max_v = (i - v0) / dv
        t_delta_v = -1.0 / dv
    else:
        step_i = 0
        t_max_v = inf
        t_delta_v = inf
    return i, j, step_i, step_j, t_max_u, t_max_v, t_delta_u, t_delta_v


@nb.njit(cache=True, nogil=True)
def traverse_pair(
    u0: float,
    v0: float,
    du_a: float,
    dv_a: float,
    du_b: float,
    dv_b: float,
    max_t: float,
    height: int,
    width: int,
    out_a: np.ndarray,
    out_b: np.ndarray,
) -> tuple[int, int]:
    """Two rays from one start, traversed in lockstep: the cells of two :func:`traverse` calls.

    Writes flat cell indices ``i * width + j`` (ray order) to ``out_a`` and ``out_b`` and
    returns how many each got. Each ray takes exactly the steps of :func:`traverse`; running two
    at once overlaps their loop-carried dependencies (each step waits on the previous one's
    comparison), which is what bounds the speed of a single traversal.
    """
    i_a, j_a, si_a, sj_a, tu_a, tv_a, dtu_a, dtv_a = _start(u0, v0, du_a, dv_a)
    i_b, j_b, si_b, sj_b, tu_b, tv_b, dtu_b, dtv_b = _start(u0, v0, du_b, dv_b)
    if i_a < 0 or j_a < 0 or i_a >= height or j_a >= width:
        return 0, 0
    cap_a = out_a.shape[0]
    cap_b = out_b.shape[0]
    n_a = 0
    n_b = 0
    live_a = cap_a > 0
    live_b = cap_b > 0
    while live_a or live_b:
        if live_a:
            out_a[n_a] = i_a * width + j_a
            n_a += 1
            if tu_a < tv_a:
                t = tu_a
                tu_a += dtu_a
                j_a += sj_a
            else:
                t = tv_a
                tv_a += dtv_a
                i_a += si_a
            live_a = not (
                t >= max_t or i_a < 0 or j_a < 0 or i_a >= height or j_a >= width or n_a >= cap_a
            )
        if live_b:
            out_b[n_b] = i_b * width + j_b
            n_b += 1
            if tu_b < tv_b:
                t = tu_b
                tu_b += dtu_b
                j_b += sj_b
            else:
                t = tv_b
                tv_b += dtv_b
                i_b += si_b
            live_b = not (
                t >= max_t or i_b < 0 or j_b < 0 or i_b >= height or j_b >= width or n_b >= cap_b
            )
    return n_a, n_b
