"""Log-odds occupancy grid with the OctoMap inverse sensor model (docs/method.md section 3).

The map owns two arrays: ``log_odds`` (float32, 0 = the p = 0.5 prior) and ``observed``
(bool, True once any beam updated the cell). Unknown means never observed, tracked
explicitly so that a cell whose log-odds returns to exactly 0 is still known.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from explorer.config import MappingConfig
from explorer.mapping.grid import GridGeometry
from explorer.mapping.raycast import max_cells, traverse


@nb.njit(cache=True, nogil=True)
def _integrate_scan(
    log_odds: np.ndarray,
    observed: np.ndarray,
    u0: float,
    v0: float,
    angles: np.ndarray,
    ranges_cells: np.ndarray,
    hits: np.ndarray,
    max_range_cells: float,
    l_hit: float,
    l_miss: float,
    l_min: float,
    l_max: float,
) -> int:
    height, width = log_odds.shape
    cap = max_cells(max_range_cells)
    buf_i = np.empty(cap, np.int64)
    buf_j = np.empty(cap, np.int64)
    lh = np.float32(l_hit)
    lm = np.float32(l_miss)
    lo = np.float32(l_min)
    hi = np.float32(l_max)
    visits = 0
    for b in range(angles.shape[0]):
        du = math.cos(angles[b])
        dv = math.sin(angles[b])
        length = ranges_cells[b] if hits[b] else max_range_cells
        n = traverse(u0, v0, du, dv, length, height, width, buf_i, buf_j)
        # The last cell listed is the one holding the end point; a hit makes it occupied.
        n_free = n - 1 if (hits[b] and n > 0) else n
        for k in range(n_free):
            i = buf_i[k]
            j = buf_j[k]
            value = log_odds[i, j] + lm
            log_odds[i, j] = lo if value < lo else value
            observed[i, j] = True
        if hits[b] and n > 0:
            i = buf_i[n - 1]
            j = buf_j[n - 1]
            value = log_odds[i, j] + lh
            log_odds[i, j] = hi if value > hi else value
            observed[i, j] = True
        visits += n
    return visits


class OccupancyMap:
    """The robot's belief: log-odds grid plus observed mask, updated scan by scan."""

    def __init__(self, geometry: GridGeometry, config: MappingConfig) -> None:
        self.geometry = geometry
        self.config = config
        self.log_odds = np.zeros(geometry.shape, np.float32)  # (H, W), 0 = unknown prior
        self.observed = np.zeros(geometry.shape, bool)  # (H, W)

    def integrate_scan(
        self,
        x_m: float,
        y_m: float,
        angles_rad: np.ndarray,
        ranges_m: np.ndarray,
        hits: np.ndarray,
        *,
        max_range_m: float,
    ) -> int:
        """Apply one scan from sensor position (x, y). Returns the number of cell updates.

        ``angles_rad`` (n,) world-frame beam directions, ``ranges_m`` (n,) measured ranges,
        ``hits`` (n,) bool: False is a max-range reading (free cells only, up to max range).
        """
        g = self.geometry
        u0, v0 = g.world_to_cell_uv(x_m, y_m)
        # Nudge the end point a hair beyond the surface so the hit cell is the wall's side.
        ranges_cells = g.cells(np.asarray(ranges_m, np.float64)) + 1e-6
        c = self.config
        return int(
            _integrate_scan(
                self.log_odds,
                self.observed,
                u0,
                v0,
                np.asarray(angles_rad, np.float64),
                ranges_cells,
                np.asarray(hits, np.bool_),
                g.cells(max_range_m),
                c.l_hit,
                c.l_miss,
                c.l_min,
                c.l_max,
            )
        )

    def mark_free_disk(self, x_m: float, y_m: float, radius_m: float) -> None:
        """Mark the cells under a disk observed free (the robot's own footprint at start)."""
        free, _ = disk_cells(self.geometry, x_m, y_m, radius_m)
        self.observed[free] = True
        self.log_odds[free] = np.minimum(self.log_odds[free], np.float32(self.config.l_miss))

    @property
    def free(self) -> np.ndarray:
        return self.observed & (self.log_odds < 0)

    @property
    def occupied(self) -> np.ndarray:
        return self.observed & (self.log_odds > 0)

    @property
    def unknown(self) -> np.ndarray:
        return ~self.observed

    def probabilities(self) -> np.ndarray:
        """(H, W) float64 occupancy probability, exactly 0.5 where unknown."""
        return 1.0 / (1.0 + np.exp(-self.log_odds.astype(np.float64)))


def disk_cells(
    geometry: GridGeometry, x_m: float, y_m: float, radius_m: float
) -> tuple[tuple[np.ndarray, np.ndarray], int]:
    """Index arrays of the in-grid cells whose centres lie within radius_m of (x, y)."""
    r_cells = int(math.ceil(geometry.cells(radius_m))) + 1
    ci, cj = geometry.world_to_cell(x_m, y_m)
    di, dj = np.mgrid[-r_cells : r_cells + 1, -r_cells : r_cells + 1]
    ii = ci + di.ravel()
    jj = cj + dj.ravel()
    cx, cy = geometry.cell_centers_m(ii, jj)
    keep = (cx - x_m) ** 2 + (cy - y_m) ** 2 <= radius_m**2
    keep &= geometry.inside(ii, jj)
    return (ii[keep], jj[keep]), int(keep.sum())
