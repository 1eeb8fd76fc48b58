"""Range sensing against the rasterised walls: the beam stops where the ground truth is occupied.

The floor plan's walls are zero-thickness polygon edges, but the ground truth the map is scored
against marks every cell an edge touches as occupied (:mod:`explorer.world.raster`). A beam
that stopped at the edge itself ends, for a wall lying on or near a cell boundary, in the cell
on the far side half the time (range noise decides), which leaves the wall cell mapped free and
the never-observable outside next to it: a phantom frontier. Casting the beam against the
rasterised walls gives them their raster thickness: the true range is the distance to the first
ground-truth-occupied cell, so a hit (with noise smaller than a cell) always lands in a cell the
ground truth marks occupied, and no beam crosses one (docs/method.md section 2).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def _first_hit(
    occupied: np.ndarray, u0: float, v0: float, du: float, dv: float, max_t: float
) -> tuple[float, float]:
    """Distances (cells) along the unit ray at which it enters and leaves the first occupied
    cell; (inf, inf) if it meets none within max_t."""
    height, width = occupied.shape
    inf = 1e300
    i = int(math.floor(v0))
    j = int(math.floor(u0))
    if i < 0 or j < 0 or i >= height or j >= width or occupied[i, j]:
        return 0.0, 0.0
    if du > 0.0:
        step_j, t_max_u, t_delta_u = 1, (j + 1.0 - u0) / du, 1.0 / du
    elif du < 0.0:
        step_j, t_max_u, t_delta_u = -1, (j - u0) / du, -1.0 / du
    else:
        step_j, t_max_u, t_delta_u = 0, inf, inf
    if dv > 0.0:
        step_i, t_max_v, t_delta_v = 1, (i + 1.0 - v0) / dv, 1.0 / dv
    elif dv < 0.0:
        step_i, t_max_v, t_delta_v = -1, (i - v0) / dv, -1.0 / dv
    else:
        step_i, t_max_v, t_delta_v = 0, inf, inf
    while True:
        if t_max_u < t_max_v:
            t = t_max_u
            t_max_u += t_delta_u
            j += step_j
        else:
            t = t_max_v
            t_max_v += t_delta_v
            i += step_i
        if t >= max_t:
            return np.inf, np.inf
        if i < 0 or j < 0 or i >= height or j >= width:
            return t, t  # the grid's edge lies in the margin, outside the plan
        if occupied[i, j]:
            return t, min(t_max_u, t_max_v)


@nb.njit(cache=True, nogil=True)
def raster_ranges(
    occupied: np.ndarray,
    u0: float,
    v0: float,
    angles_rad: np.ndarray,
    max_t: float,
) -> np.ndarray:
    """(n, 2) float64: where each beam enters and leaves its first occupied cell, in cells
    from (u0, v0); inf where no occupied cell lies within max_t."""
    out = np.empty((angles_rad.shape[0], 2))
    for b in range(angles_rad.shape[0]):
        t_in, t_out = _first_hit(
            occupied, u0, v0, math.cos(angles_rad[b]), math.sin(angles_rad[b]), max_t
        )
        out[b, 0] = t_in
        out[b, 1] = t_out
    return out
