"""Ground-truth occupancy of a floor plan, keeping thin interior walls.

Filling the polygon at cell centres alone loses walls: a HouseExpo interior wall is a notch
about 0.1 m wide, so whether any cell centre falls inside it is luck, and the cells the wall
edges pass through come out free (docs/method.md section 2). Here a cell is free only if its
centre is inside the polygon AND no polygon edge passes through it; every cell an edge touches
is occupied (an exact supercover traversal of each edge).
Grid convention: :mod:`explorer.mapping.grid`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry
from explorer.world.floorplan import FloorPlan, Plan
from explorer.world.gridmap import GRID_MAX_CELLS, GridPlan

_MAX_CELLS = 200_000_000
"""Refuse grids larger than this (a resolution typo would otherwise exhaust memory)."""


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """Ground-truth occupancy of a plan on the mapping grid."""

    occupied: np.ndarray
    """(H, W) bool, True = occupied (outside the polygon or on a wall edge)."""
    geometry: GridGeometry
    """Placement of the grid: origin = bbox_min - margin, resolution, shape."""

    @property
    def free(self) -> np.ndarray:
        """(H, W) bool, True = free (inside the polygon and touched by no edge)."""
        return ~self.occupied


def plan_geometry(
    plan: Plan,
    *,
    resolution_m: float,
    margin_m: float,
    offset_m: float = 0.0,
    max_cells: int = _MAX_CELLS,
) -> GridGeometry:
    """Grid covering the plan's bbox plus ``margin_m`` on every side (a grid plan's bbox is
    its source grid's box).

    ``offset_m`` moves the origin that much further down and left in x and y (a fraction
    of a cell), so the walls fall elsewhere inside their cells. A grid of more than
    ``max_cells`` cells is an InputError.
    """
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise InputError(f"resolution_m must be a positive number, got {resolution_m!r}")
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise InputError(f"margin_m must be a non-negative number, got {margin_m!r}")
    ox = plan.bbox_min[0] - margin_m - offset_m
    oy = plan.bbox_min[1] - margin_m - offset_m
    # The small tolerance keeps an exact multiple from gaining a spurious extra column.
    width = max(1, math.ceil((plan.bbox_max[0] + margin_m - ox) / resolution_m - 1e-9))
    height = max(1, math.ceil((plan.bbox_max[1] + margin_m - oy) / resolution_m - 1e-9))
    if width * height > max_cells:
        raise InputError(
            f"a {height} x {width} grid at resolution_m={resolution_m} is too large; "
            "use a coarser resolution"
        )
    return GridGeometry(
        origin_x_m=ox, origin_y_m=oy, resolution_m=resolution_m, height=height, width=width
    )


def fill_polygon(plan: FloorPlan, geometry: GridGeometry) -> np.ndarray:
    """(H, W) bool: cell centre strictly inside the polygon (even-odd rule, scanline).

    This alone is the "naive" raster that erases thin walls; :func:`rasterize` adds the edges.
    """
    seg = plan.segments()
    _, y_c = geometry.cell_centers_m(np.arange(geometry.height), 0)  # (H,)
    y1, y2 = seg[:, 1:2], seg[:, 3:4]  # (N, 1)
    # Half-open crossing rule: an edge counts for a row if the row's y lies in [min, max).
    crosses = (y1 <= y_c[None, :]) != (y2 <= y_c[None, :])  # (N, H)
    e_idx, row = np.nonzero(crosses)
    s = seg[e_idx]
    t = (y_c[row] - s[:, 1]) / (s[:, 3] - s[:, 1])
    x_int = s[:, 0] + t * (s[:, 2] - s[:, 0])
    # First column whose centre lies right of the crossing; toggling there and taking the
    # running parity marks the centres between consecutive crossings.
    col = np.floor(geometry.world_to_uv(x_int, 0.0)[0] - 0.5).astype(np.int64) + 1
    col = np.clip(col, 0, geometry.width)
    toggles = np.zeros((geometry.height, geometry.width + 1), dtype=np.int64)
    np.add.at(toggles, (row, col), 1)
    parity = np.cumsum(toggles[:, : geometry.width], axis=1) % 2
    return parity.astype(bool)


@nb.njit(cache=True, nogil=True)
def _mark_segments_kernel(seg_uv: np.ndarray, out: np.ndarray) -> None:
    # Amanatides-Woo from one end point to the other, clamped to the grid; the end cell is
    # always included, so a segment marks every cell its closed extent touches in its
    # interior (a pass exactly through a cell corner marks one extra side cell).
    height, width = out.shape
    for k in range(seg_uv.shape[0]):
        u0, v0, u1, v1 = seg_uv[k, 0], seg_uv[k, 1], seg_uv[k, 2], seg_uv[k, 3]
        j = min(max(int(math.floor(u0)), 0), width - 1)
        i = min(max(int(math.floor(v0)), 0), height - 1)
        j_end = min(max(int(math.floor(u1)), 0), width - 1)
        i_end = min(max(int(math.floor(v1)), 0), height - 1)
        du, dv = u1 - u0, v1 - v0
        if du > 0.0:
            step_j, t_max_u, t_delta_u = 1, (math.floor(u0) + 1.0 - u0) / du, 1.0 / du
        elif du < 0.0:
            step_j, t_max_u, t_delta_u = -1, (math.floor(u0) - u0) / du, -1.0 / du
        else:
            step_j, t_max_u, t_delta_u = 0, 2.0, 2.0
        if dv > 0.0:
            step_i, t_max_v, t_delta_v = 1, (math.floor(v0) + 1.0 - v0) / dv, 1.0 / dv
        elif dv < 0.0:
            step_i, t_max_v, t_delta_v = -1, (math.floor(v0) - v0) / dv, -1.0 / dv
        else:
            step_i, t_max_v, t_delta_v = 0, 2.0, 2.0
        out[i, j] = True
        out[i_end, j_end] = True
        for _ in range(abs(j_end - j) + abs(i_end - i) + 2):
            if t_max_u < t_max_v:
                if t_max_u > 1.0:
                    break
                t_max_u += t_delta_u
                j += step_j
            else:
                if t_max_v > 1.0:
                    break
                t_max_v += t_delta_v
                i += step_i
            if 0 <= i < height and 0 <= j < width:
                out[i, j] = True


def mark_segments(segments_m: np.ndarray, geometry: GridGeometry) -> np.ndarray:
    """(H, W) bool: cells that any segment (``(N, 4)`` x1, y1, x2, y2 in metres) touches."""
    seg = np.asarray(segments_m, dtype=np.float64).reshape(-1, 4)
    seg_uv = np.empty_like(seg)
    seg_uv[:, 0::2], seg_uv[:, 1::2] = geometry.world_to_uv(seg[:, 0::2], seg[:, 1::2])
    out = np.zeros(geometry.shape, dtype=np.bool_)
    _mark_segments_kernel(np.ascontiguousarray(seg_uv), out)
    return out


def rasterize(
    plan: Plan, *, resolution_m: float = 0.1, margin_m: float = 0.5, offset_m: float = 0.0
) -> GroundTruth:
    """Ground truth of ``plan``: occupied = outside the polygon or touched by an edge; for a
    grid plan, the grid resampled with "occupied wins" (:mod:`explorer.world.gridmap`).

    ``offset_m``: see :func:`plan_geometry`.

    Raises InputError for a non-positive resolution, a negative margin, or a plan that leaves
    no free cell at this resolution.
    """
    if isinstance(plan, GridPlan):
        geometry = plan_geometry(
            plan, resolution_m=resolution_m, margin_m=margin_m, max_cells=GRID_MAX_CELLS
        )
        if offset_m:
            # One more row and column keep the margin covered after the shift.
            geometry = dataclasses.replace(
                geometry,
                origin_x_m=geometry.origin_x_m - offset_m,
                origin_y_m=geometry.origin_y_m - offset_m,
                height=geometry.height + 1,
                width=geometry.width + 1,
            )
        occupied = plan.ground_truth_occupied(geometry)
    else:
        geometry = plan_geometry(
            plan, resolution_m=resolution_m, margin_m=margin_m, offset_m=offset_m
        )
        inside = fill_polygon(plan, geometry)
        occupied = ~inside | mark_segments(plan.segments(), geometry)
    if occupied.all():
        raise InputError(
            f"floor plan {plan.plan_id!r} has no free cell at resolution {resolution_m} m; "
            "its rooms are narrower than one cell"
        )
    occupied.setflags(write=False)
    return GroundTruth(occupied=occupied, geometry=geometry)
