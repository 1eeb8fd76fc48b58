"""Grid geometry: how world coordinates in metres map to cells.

Convention used everywhere: a grid is indexed ``[row, col]`` = ``[i, j]``; row i covers
``y in [origin_y + i*res, origin_y + (i+1)*res)`` and column j covers
``x in [origin_x + j*res, origin_x + (j+1)*res)``. "Cell coordinates" are continuous
``(u, v) = ((x - origin_x)/res, (y - origin_y)/res)``, so cell (i, j) spans
``u in [j, j+1)`` and ``v in [i, i+1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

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
        return (
            (x_m - self.origin_x_m) / self.resolution_m,
            (y_m - self.origin_y_m) / self.resolution_m,
        )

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

    def to_dict(self) -> dict[str, float | int]:
        return {
            "origin_x_m": self.origin_x_m,
            "origin_y_m": self.origin_y_m,
            "resolution_m": self.resolution_m,
            "height": self.height,
            "width": self.width,
        }
