"""Grid geometry: how world coordinates in metres map to cells.

Convention used everywhere: a grid is indexed ``[row, col]`` = ``[i, j]``; row i covers
``y in [origin_y + i*res, origin_y + (i+1)*res)`` and column j covers
``x in [origin_x + j*res, origin_x + (j+1)*res)``. "Cell coordinates" are continuous
``(u, v) = ((x - origin_x)/res, (y - origin_y)/res)``, so cell (i, j) spans
``u in [j, j+1)`` and ``v in [i, i+1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class GridGeometry:
    """Placement of an (H, W) grid in the world frame."""

    origin_x_m: float
    """World x of the grid's left edge (column 0)."""
    origin_y_m: float
    """World y of the grid's bottom edge (row 0)."""
    resolution_m: float
    """Cell side in metres."""
    height: int
    """Number of rows (y direction)."""
    width: int
    """Number of columns (x direction)."""

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def world_to_cell_uv(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Continuous cell coordinates (u along columns, v along rows)."""
        u, v = self.world_to_uv(x_m, y_m)
        return float(u), float(v)

    def world_to_cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Integer (row, col) of the cell holding the point (may lie outside the grid)."""
        u, v = self.world_to_cell_uv(x_m, y_m)
        return (int(np.floor(v)), int(np.floor(u)))

    def cell_center_m(self, i: float, j: float) -> tuple[float, float]:
        """World (x, y) of the centre of cell (i, j); accepts fractional indices."""
        return (
            self.origin_x_m + (float(j) + 0.5) * self.resolution_m,
            self.origin_y_m + (float(i) + 0.5) * self.resolution_m,
        )

    # --- Conversions, scalar or elementwise over arrays; every module and sink uses these.

    def cells(self, length_m: Any) -> Any:
        """A length in cells (a range, a radius): ``length_m / resolution_m``."""
        return length_m / self.resolution_m

    def metres(self, length_cells: Any) -> Any:
        """A length (or array of lengths) in cells back to metres."""
        return length_cells * self.resolution_m

    def world_to_uv(self, x_m: Any, y_m: Any) -> tuple[Any, Any]:
        """Continuous cell coordinates (u, v) of world points (scalars or arrays)."""
        u = (x_m - self.origin_x_m) / self.resolution_m
        v = (y_m - self.origin_y_m) / self.resolution_m
        return u, v

    def world_to_uv_array(self, xy_m: np.ndarray) -> np.ndarray:
        """(N, 2) world (x, y) in metres -> (N, 2) float64 cell coordinates (u, v)."""
        xy = np.asarray(xy_m, np.float64).reshape(-1, 2)
        u, v = self.world_to_uv(xy[:, 0], xy[:, 1])
        return np.stack([u, v], axis=1)

    def uv_to_world(self, u: Any, v: Any) -> tuple[Any, Any]:
        """World (x, y) of continuous cell coordinates (the inverse of :meth:`world_to_uv`)."""
        return self.origin_x_m + u * self.resolution_m, self.origin_y_m + v * self.resolution_m

    def world_to_cells(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integer (rows, cols) int64 of the cells holding world points (may lie outside)."""
        u, v = self.world_to_uv(np.asarray(x_m), np.asarray(y_m))
        return np.floor(v).astype(np.int64), np.floor(u).astype(np.int64)

    def cell_centers_m(self, i: Any, j: Any) -> tuple[Any, Any]:
        """World (x, y) of cell centres, elementwise over index arrays (fractional allowed)."""
        return (
            self.origin_x_m + (j + 0.5) * self.resolution_m,
            self.origin_y_m + (i + 0.5) * self.resolution_m,
        )

    def inside(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """bool, elementwise over index arrays: the cell (i, j) lies in the grid."""
        return (i >= 0) & (j >= 0) & (i < self.height) & (j < self.width)

    @property
    def extent_m(self) -> tuple[float, float]:
        """(width, height) of the grid in metres."""
        return self.width * self.resolution_m, self.height * self.resolution_m

    def ray_buffer_len(self, max_range_m: float) -> int:
        """Cells a buffer needs for one ray traversal of ``max_range_m`` (see ray_buffer_len)."""
        return ray_buffer_len(self.cells(max_range_m))

    def to_dict(self) -> dict[str, float | int]:
        return {
            "origin_x_m": self.origin_x_m,
            "origin_y_m": self.origin_y_m,
            "resolution_m": self.resolution_m,
            "height": self.height,
            "width": self.width,
        }


def ray_buffer_len(max_t_cells: float) -> int:
    """A buffer length that always holds one grid traversal of length ``max_t_cells``.

    A segment of length t crosses at most ceil(t) + 1 column and ceil(t) + 1 row boundaries;
    the margin covers the start cell and end points nudged past a surface. Plain arithmetic,
    so that the compiled kernels use this same function (jitted in explorer/mapping/raycast.py).
    """
    return 2 * int(math.ceil(max_t_cells)) + 8
