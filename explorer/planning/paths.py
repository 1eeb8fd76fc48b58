"""Path planning on the inflated map: inflation, shortest paths (A* and its full-field twin).

Occupied and unknown cells are inflated by the robot radius; the robot plans over what is
left. ``distance_field`` is Dijkstra from the robot (A* with a zero heuristic): one search
gives the path cost to every candidate viewpoint. ``astar`` plans the path to the chosen
goal with the octile heuristic; both return the same optimal length (a test checks it).
Moves are 8-connected without cutting corners; lengths are in metres.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from explorer.mapping.raycast import traverse

SQRT2 = math.sqrt(2.0)


def inflate(obstacles: np.ndarray, radius_cells: float) -> np.ndarray:
    """(H, W) bool: cells whose centre lies within radius_cells of an obstacle cell's centre."""
    r = int(math.floor(radius_cells))
    out = obstacles.copy()
    h, w = obstacles.shape
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            if (di == 0 and dj == 0) or di * di + dj * dj > radius_cells * radius_cells:
                continue
            src = obstacles[max(0, -di) : h - max(0, di), max(0, -dj) : w - max(0, dj)]
            out[max(0, di) : h - max(0, -di), max(0, dj) : w - max(0, -dj)] |= src
    return out


@nb.njit(cache=True, nogil=True)
def _heap_push(keys: np.ndarray, vals: np.ndarray, size: int, key: float, val: int) -> int:
    k = size
    keys[k] = key
    vals[k] = val
    while k > 0:
        parent = (k - 1) // 2
        # Ties pop the smaller cell index first: deterministic expansion order.
        if keys[parent] > keys[k] or (keys[parent] == keys[k] and vals[parent] > vals[k]):
            keys[parent], keys[k] = keys[k], keys[parent]
            vals[parent], vals[k] = vals[k], vals[parent]
            k = parent
        else:
            break
    return size + 1


@nb.njit(cache=True, nogil=True)
def _heap_pop(keys: np.ndarray, vals: np.ndarray, size: int) -> tuple[float, int, int]:
    key = keys[0]
    val = vals[0]
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    k = 0
    while True:
        a = 2 * k + 1
        b = a + 1
        m = k
        if a < size and (keys[a] < keys[m] or (keys[a] == keys[m] and vals[a] < vals[m])):
            m = a
        if b < size and (keys[b] < keys[m] or (keys[b] == keys[m] and vals[b] < vals[m])):
            m = b
        if m == k:
            break
        keys[m], keys[k] = keys[k], keys[m]
        vals[m], vals[k] = vals[k], vals[m]
        k = m
    return key, val, size


@nb.njit(cache=True, nogil=True)
def _search(
    passable: np.ndarray, si: int, sj: int, gi: int, gj: int
) -> tuple[np.ndarray, np.ndarray]:
    """Shortest 8-connected paths in cells. gi < 0: full Dijkstra field, else A* to (gi, gj)."""
    h, w = passable.shape
    dist = np.full(h * w, np.inf)
    parent = np.full(h * w, -1, np.int64)
    closed = np.zeros(h * w, np.bool_)
    cap = 8 * h * w + 8
    keys = np.empty(cap)
    vals = np.empty(cap, np.int64)
    start = si * w + sj
    dist[start] = 0.0
    size = _heap_push(keys, vals, 0, 0.0, start)
    goal = gi * w + gj if gi >= 0 else -1
    while size > 0:
        _, c, size = _heap_pop(keys, vals, size)
        if closed[c]:
            continue
        closed[c] = True
        if c == goal:
            break
        i = c // w
        j = c % w
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                ni = i + di
                nj = j + dj
                if ni < 0 or nj < 0 or ni >= h or nj >= w or not passable[ni, nj]:
                    continue
                if di != 0 and dj != 0 and not (passable[i, nj] and passable[ni, j]):
                    continue
                n = ni * w + nj
                nd = dist[c] + (SQRT2 if di != 0 and dj != 0 else 1.0)
                if nd < dist[n]:
                    dist[n] = nd
                    parent[n] = c
                    prio = nd
                    if goal >= 0:
                        ai = abs(ni - gi)
                        aj = abs(nj - gj)
                        prio += (SQRT2 - 1.0) * min(ai, aj) + max(ai, aj)
                    size = _heap_push(keys, vals, size, prio, n)
    return dist.reshape(h, w), parent


def distance_field(passable: np.ndarray, start_ij: tuple[int, int]) -> np.ndarray:
    """(H, W) float64 shortest-path length in cells from the start (inf = unreachable)."""
    dist, _ = _search(passable, start_ij[0], start_ij[1], -1, -1)
    return dist


def astar(
    passable: np.ndarray, start_ij: tuple[int, int], goal_ij: tuple[int, int]
) -> tuple[np.ndarray, float]:
    """A* path ((P, 2) int64 cells, start first) and its length in cells; (empty, inf) if none."""
    dist, parent = _search(passable, start_ij[0], start_ij[1], goal_ij[0], goal_ij[1])
    w = passable.shape[1]
    length = float(dist[goal_ij])
    if not math.isfinite(length):
        return np.zeros((0, 2), np.int64), math.inf
    cells = [goal_ij[0] * w + goal_ij[1]]
    while cells[-1] != start_ij[0] * w + start_ij[1]:
        cells.append(int(parent[cells[-1]]))
    flat = np.array(cells[::-1], np.int64)
    return np.stack([flat // w, flat % w], axis=1), length


@nb.njit(cache=True, nogil=True)
def _weighted_search(cost: np.ndarray, si: int, sj: int) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra over cells whose entry costs ``cost`` per cell of length (inf = impassable)."""
    h, w = cost.shape
    dist = np.full(h * w, np.inf)
    parent = np.full(h * w, -1, np.int64)
    closed = np.zeros(h * w, np.bool_)
    cap = 8 * h * w + 8
    keys = np.empty(cap)
    vals = np.empty(cap, np.int64)
    start = si * w + sj
    dist[start] = 0.0
    size = _heap_push(keys, vals, 0, 0.0, start)
    while size > 0:
        _, c, size = _heap_pop(keys, vals, size)
        if closed[c]:
            continue
        closed[c] = True
        i = c // w
        j = c % w
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                ni = i + di
                nj = j + dj
                if ni < 0 or nj < 0 or ni >= h or nj >= w or not math.isfinite(cost[ni, nj]):
                    continue
                if di != 0 and dj != 0:
                    if not (math.isfinite(cost[i, nj]) and math.isfinite(cost[ni, j])):
                        continue
                n = ni * w + nj
                nd = dist[c] + (SQRT2 if di != 0 and dj != 0 else 1.0) * cost[ni, nj]
                if nd < dist[n]:
                    dist[n] = nd
                    parent[n] = c
                    size = _heap_push(keys, vals, size, nd, n)
    return dist.reshape(h, w), parent


def weighted_distance_field(cost: np.ndarray, start_ij: tuple[int, int]) -> np.ndarray:
    """(H, W) float64 least cost from the start; a move's cost is its length in cells times
    the ``cost`` of the cell it enters ((H, W) float64 >= 1, inf = impassable)."""
    dist, _ = _weighted_search(np.ascontiguousarray(cost, np.float64), start_ij[0], start_ij[1])
    return dist


def weighted_path(
    cost: np.ndarray, start_ij: tuple[int, int], goal_ij: tuple[int, int]
) -> np.ndarray:
    """(P, 2) int64 least-cost cell path, start first (empty if the goal is unreachable)."""
    dist, parent = _weighted_search(
        np.ascontiguousarray(cost, np.float64), start_ij[0], start_ij[1]
    )
    if not math.isfinite(float(dist[goal_ij])):
        return np.zeros((0, 2), np.int64)
    w = cost.shape[1]
    cells = [goal_ij[0] * w + goal_ij[1]]
    while cells[-1] != start_ij[0] * w + start_ij[1]:
        cells.append(int(parent[cells[-1]]))
    flat = np.array(cells[::-1], np.int64)
    return np.stack([flat // w, flat % w], axis=1)


@nb.njit(cache=True, nogil=True)
def line_clear(passable: np.ndarray, u0: float, v0: float, u1: float, v1: float) -> bool:
    du = u1 - u0
    dv = v1 - v0
    length = math.sqrt(du * du + dv * dv)
    if length < 1e-12:
        return True
    buf_i = np.empty(2 * int(math.ceil(length)) + 8, np.int64)
    buf_j = np.empty_like(buf_i)
    h, w = passable.shape
    n = traverse(u0, v0, du / length, dv / length, length, h, w, buf_i, buf_j)
    for k in range(n):
        if not passable[buf_i[k], buf_j[k]]:
            return False
    return True


def shortcut_path(passable: np.ndarray, cells_ij: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight pruning of a cell path: (K, 2) float64 cell-centre waypoints (v, u).

    Keeps the start; from each kept waypoint jumps to the farthest later cell that a straight
    line over passable cells reaches, so the robot drives straight segments, not grid zigzags.
    """
    if len(cells_ij) == 0:
        return np.zeros((0, 2), np.float64)
    pts = cells_ij.astype(np.float64) + 0.5
    return pts[_shortcut_indices(passable, pts)]


@nb.njit(cache=True, nogil=True)
def _shortcut_indices(passable: np.ndarray, pts: np.ndarray) -> np.ndarray:
    kept = np.empty(len(pts), np.int64)
    kept[0] = 0
    n_kept = 1
    k = 0
    while k < len(pts) - 1:
        nxt = k + 1
        for m in range(len(pts) - 1, k + 1, -1):
            if line_clear(passable, pts[k, 1], pts[k, 0], pts[m, 1], pts[m, 0]):
                nxt = m
                break
        kept[n_kept] = nxt
        n_kept += 1
        k = nxt
    return kept[:n_kept]


def polyline_cells(points_uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(N, 2) int64 unique (row, col) cells crossed by the polyline through ``points_uv``."""
    out = []
    for (u0, v0), (u1, v1) in zip(points_uv[:-1], points_uv[1:], strict=True):
        du, dv = u1 - u0, v1 - v0
        length = math.hypot(du, dv)
        if length < 1e-12:
            continue
        buf_i = np.empty(2 * int(math.ceil(length)) + 8, np.int64)
        buf_j = np.empty_like(buf_i)
        n = traverse(u0, v0, du / length, dv / length, length, shape[0], shape[1], buf_i, buf_j)
        out.append(np.stack([buf_i[:n], buf_j[:n]], axis=1))
    if not out:
        return np.zeros((0, 2), np.int64)
    return np.unique(np.concatenate(out), axis=0)


@nb.njit(cache=True, nogil=True)
def sees_any(
    occupied: np.ndarray, u0: float, v0: float, targets_ij: np.ndarray, max_range_cells: float
) -> bool:
    """True if a straight line from (u0, v0) reaches the centre of one of ``targets_ij``.

    The line may cross free and unknown cells but no occupied cell, and the target must lie
    within the sensor range. Used to keep only viewpoints that can observe their frontier.
    """
    h, w = occupied.shape
    buf_i = np.empty(2 * int(math.ceil(max_range_cells)) + 8, np.int64)
    buf_j = np.empty_like(buf_i)
    for k in range(targets_ij.shape[0]):
        ti = targets_ij[k, 0]
        tj = targets_ij[k, 1]
        du = tj + 0.5 - u0
        dv = ti + 0.5 - v0
        length = math.sqrt(du * du + dv * dv)
        if length > max_range_cells:
            continue
        if length < 1e-9:
            return True
        n = traverse(u0, v0, du / length, dv / length, length, h, w, buf_i, buf_j)
        clear = True
        for m in range(n):
            i = buf_i[m]
            j = buf_j[m]
            if i == ti and j == tj:
                break
            if occupied[i, j]:
                clear = False
                break
        if clear:
            return True
    return False
