"""Observable coverage: coverage over the free cells a robot could observe at all (issue 24, 4).

Coverage divides by every ground-truth free cell, including free pockets no pose can see (a
rack's inside, a sealed room): a run that observed everything observable reads below 1. The
*observable set* of a ground-truth grid is the free cells seen, within sensor range, from some
reachable, collision-free pose:

- poses: every cell centre of the grid whose distance to every occupied cell's centre is at
  least the robot radius (the planner's inflation, :func:`explorer.planning.paths.inflate`), in
  the largest 4-connected component of such cells (the robot's start pose needs more clearance
  still, so it lies in a component of this space; the largest is taken, per plan, so that the
  set does not depend on the seed);
- from each pose, :data:`RAYS` rays over the full circle (the robot can turn), traversed with
  the mapping's exact grid traversal out to ``sensor.max_range_m``, each ending at the first
  occupied cell; the free cells before it are observable.

That is a sample of poses (cell centres) and directions, so it may miss a cell a pose between
two centres would graze; a run's denominator is therefore the observable set *united with the
cells the run observed*, so that ``coverage_observable`` never exceeds 1.

The rollout computes it once, at the end of a run (:func:`run_coverage_observable`, into the
run summary), casting only from the poses within range of a free cell the run did not observe:
the same value as from the whole set, at a fraction of its cost for a run that saw nearly
everything. ``analysis.observable`` caches the whole set per plan for older logs.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from explorer.mapping.grid import ray_buffer_len
from explorer.mapping.raycast import traverse
from explorer.planning.paths import inflate

RAYS = 720
"""Rays per pose over the full circle (0.5 degree apart: at 5 m a 0.1 m cell subtends 1.1)."""

_REACH_MARGIN_CELLS = 2.0
"""A ray cast out to ``range_cells`` ends in a cell whose centre is within ``range_cells +
sqrt(2)/2`` of the pose: poses farther than ``range_cells`` plus this from every target cannot
see one."""


@nb.njit(cache=True, nogil=True)
def _visible_kernel(poses, angles, max_t, cap, occupied, out):  # type: ignore[no-untyped-def]
    height, width = occupied.shape
    buf_i = np.empty(cap, np.int64)
    buf_j = np.empty(cap, np.int64)
    for p in range(poses.shape[0]):
        u0 = poses[p, 1] + 0.5
        v0 = poses[p, 0] + 0.5
        for a in range(angles.shape[0]):
            n = traverse(
                u0, v0, math.cos(angles[a]), math.sin(angles[a]), max_t, height, width, buf_i, buf_j
            )
            for k in range(n):
                i, j = buf_i[k], buf_j[k]
                if occupied[i, j]:
                    break
                out[i, j] = True


def _largest_component(mask: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    labels, n = ndimage.label(mask)
    if n == 0:
        return mask
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return np.asarray(labels == int(np.argmax(sizes)))


def observable_free(
    occupied: np.ndarray,  # (H, W) bool ground truth
    *,
    radius_cells: float,
    range_cells: float,
    rays: int = RAYS,
    targets: np.ndarray | None = None,  # (H, W) bool: only these cells are asked about
) -> np.ndarray:
    """(H, W) bool: free cells seen from some collision-free, reachable pose (module doc).

    With ``targets``, the answer for those cells only (False elsewhere), cast from the poses
    that can reach one: the same cells as the whole set's ``& targets``."""
    occupied = np.ascontiguousarray(occupied, dtype=np.bool_)
    poses_mask = _largest_component(~inflate(occupied, radius_cells))
    if targets is not None:
        from scipy import ndimage

        targets = np.asarray(targets, dtype=bool) & ~occupied
        if not targets.any():
            return np.zeros(occupied.shape, np.bool_)
        near = ndimage.distance_transform_edt(~targets) <= range_cells + _REACH_MARGIN_CELLS
        poses_mask = poses_mask & near
    poses = np.argwhere(poses_mask).astype(np.float64)
    out = np.zeros(occupied.shape, np.bool_)
    angles = 2 * math.pi * np.arange(rays) / rays
    if len(poses):
        _visible_kernel(
            poses, angles, float(range_cells), ray_buffer_len(range_cells), occupied, out
        )
    out &= ~occupied
    return out if targets is None else out & targets


def coverage_observable(
    observable: np.ndarray,  # (H, W) bool
    free: np.ndarray,  # (H, W) bool ground-truth free
    observed: np.ndarray,  # (H, W) bool, the map's observed mask
) -> float:
    """Observed free cells over (observable set united with the observed free cells)."""
    seen = observed & free
    denominator = np.count_nonzero((observable & free) | seen)
    return float(np.count_nonzero(seen) / denominator) if denominator else 1.0


def run_coverage_observable(
    occupied: np.ndarray,  # (H, W) bool ground truth
    observed: np.ndarray,  # (H, W) bool, the map's observed mask at the end of the run
    *,
    radius_cells: float,
    range_cells: float,
) -> float:
    """:func:`coverage_observable` of a run's map, asking only about the free cells it did not
    observe (:func:`observable_free` with ``targets``): the observed ones are in the
    denominator anyway."""
    occupied = np.asarray(occupied, dtype=bool)
    observed = np.asarray(observed, dtype=bool)
    free = ~occupied
    unseen = observable_free(
        occupied, radius_cells=radius_cells, range_cells=range_cells, targets=free & ~observed
    )
    return coverage_observable(unseen, free, observed)
