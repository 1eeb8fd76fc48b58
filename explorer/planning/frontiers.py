"""Frontier detection (docs/method.md section 4): BFS from the robot over free cells, 8-connected
groups.

A frontier cell is an unknown cell with a free 4-neighbour that a breadth-first search from
the robot's cell reaches over free cells. Groups are labelled in row-major order of their
first cell, so frontier indices are deterministic.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from explorer.records import FrontierSet


@nb.njit(cache=True, nogil=True)
def reachable_free(free: np.ndarray, start_i: int, start_j: int) -> np.ndarray:
    """(H, W) bool: free cells 4-connected to the start cell (the start always counts)."""
    height, width = free.shape
    seen = np.zeros((height, width), np.bool_)
    if start_i < 0 or start_j < 0 or start_i >= height or start_j >= width:
        return seen
    queue = np.empty(height * width, np.int64)
    head = 0
    tail = 0
    seen[start_i, start_j] = True
    queue[tail] = start_i * width + start_j
    tail += 1
    while head < tail:
        c = queue[head]
        head += 1
        i = c // width
        j = c % width
        for k in range(4):
            ni = i + (1 if k == 0 else -1 if k == 1 else 0)
            nj = j + (1 if k == 2 else -1 if k == 3 else 0)
            if 0 <= ni < height and 0 <= nj < width and free[ni, nj] and not seen[ni, nj]:
                seen[ni, nj] = True
                queue[tail] = ni * width + nj
                tail += 1
    return seen


@nb.njit(cache=True, nogil=True)
def _frontier_mask(unknown: np.ndarray, reach: np.ndarray, excluded: np.ndarray) -> np.ndarray:
    height, width = unknown.shape
    out = np.zeros((height, width), np.bool_)
    for i in range(height):
        for j in range(width):
            if not unknown[i, j] or excluded[i, j]:
                continue
            if (
                (i > 0 and reach[i - 1, j])
                or (i + 1 < height and reach[i + 1, j])
                or (j > 0 and reach[i, j - 1])
                or (j + 1 < width and reach[i, j + 1])
            ):
                out[i, j] = True
    return out


@nb.njit(cache=True, nogil=True)
def _label8(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """8-connected components: (cells (N, 2) grouped by label, offsets (L + 1,), L)."""
    height, width = mask.shape
    label = np.full((height, width), -1, np.int64)
    n_cells = int(mask.sum())
    cells = np.empty((n_cells, 2), np.int32)
    offsets = np.zeros(n_cells + 1, np.int64)
    n_labels = 0
    pos = 0
    for si in range(height):
        for sj in range(width):
            if not mask[si, sj] or label[si, sj] >= 0:
                continue
            label[si, sj] = n_labels
            start = pos
            cells[pos, 0] = si
            cells[pos, 1] = sj
            pos += 1
            head = start
            while head < pos:
                i = cells[head, 0]
                j = cells[head, 1]
                head += 1
                for di in range(-1, 2):
                    for dj in range(-1, 2):
                        ni = i + di
                        nj = j + dj
                        if 0 <= ni < height and 0 <= nj < width:
                            if mask[ni, nj] and label[ni, nj] < 0:
                                label[ni, nj] = n_labels
                                cells[pos, 0] = ni
                                cells[pos, 1] = nj
                                pos += 1
            n_labels += 1
            offsets[n_labels] = pos
    return cells, offsets[: n_labels + 1], n_labels


def detect_frontiers(
    free: np.ndarray,
    unknown: np.ndarray,
    robot_cell: tuple[int, int],
    *,
    min_cells: int,
    excluded: np.ndarray | None = None,
) -> FrontierSet:
    """Frontier groups of at least ``min_cells`` cells, seen from the robot's cell.

    ``free``/``unknown``: (H, W) bool. ``excluded``: (H, W) bool cells never to count as
    frontier (cells given up after repeated unsuccessful visits).
    """
    free_start = free.copy()
    i, j = robot_cell
    if 0 <= i < free.shape[0] and 0 <= j < free.shape[1]:
        free_start[i, j] = True
    reach = reachable_free(free_start, i, j)
    if excluded is None:
        excluded = np.zeros(free.shape, bool)
    mask = _frontier_mask(unknown, reach, excluded)
    cells, offsets, n = _label8(mask)
    keep = [f for f in range(n) if offsets[f + 1] - offsets[f] >= min_cells]
    if not keep:
        return FrontierSet.empty()
    parts = [cells[offsets[f] : offsets[f + 1]] for f in keep]
    sizes = np.array([len(p) for p in parts], np.int64)
    return FrontierSet(
        cells_ij=np.concatenate(parts).astype(np.int32),
        offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        centroids_ij=np.array([p.mean(axis=0) for p in parts], np.float64),
    )
