"""Frontier detection and path planning on hand-made grids."""

from __future__ import annotations

import math

import numpy as np
import pytest

from explorer.planning.frontiers import detect_frontiers
from explorer.planning.paths import astar, distance_field, inflate, sees_any, shortcut_path


def test_frontier_cells_groups_and_min_size() -> None:
    free = np.zeros((12, 12), bool)
    unknown = np.ones((12, 12), bool)
    free[2:8, 2:8] = True
    unknown[2:8, 2:8] = False
    unknown[2:8, 8] = False  # a known wall on the right side: no frontier there
    fs = detect_frontiers(free, unknown, (4, 4), min_cells=5)
    cells = {tuple(c) for c in fs.cells_ij}
    expected = (
        {(1, j) for j in range(2, 8)}
        | {(8, j) for j in range(2, 8)}
        | {(i, 1) for i in range(2, 8)}
    )
    assert cells == expected
    # The three sides touch diagonally at the corners, (1, 2)-(2, 1): one 8-connected group.
    assert fs.count == 1 and len(fs.cells_ij) == 18
    assert np.allclose(fs.centroids_ij[0], np.array(sorted(expected)).mean(axis=0))
    assert detect_frontiers(free, unknown, (4, 4), min_cells=19).count == 0


def test_separate_groups_are_indexed_in_row_major_order() -> None:
    free = np.zeros((10, 20), bool)
    free[5, 2:18] = True
    unknown = ~free
    unknown[6, :] = False  # known (occupied) below the corridor
    unknown[4, 9:11] = False  # a known gap splits the frontier above into two groups
    fs = detect_frontiers(free, unknown, (5, 5), min_cells=5)
    assert fs.count == 2
    assert fs.cells_of(0)[:, 1].max() < 9 < 11 <= fs.cells_of(1)[:, 1].min()


def test_frontier_needs_reachable_free_neighbour() -> None:
    free = np.zeros((10, 20), bool)
    unknown = np.ones((10, 20), bool)
    free[2:8, 2:6] = True
    free[2:8, 12:18] = True  # a free island the robot cannot reach
    unknown[free] = False
    fs = detect_frontiers(free, unknown, (4, 3), min_cells=1)
    assert fs.cells_ij[:, 1].max() <= 6


def test_astar_matches_dijkstra_and_avoids_corner_cutting() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        passable = rng.random((30, 30)) > 0.25
        passable[0, 0] = passable[29, 29] = True
        dist = distance_field(passable, (0, 0))
        path, length = astar(passable, (0, 0), (29, 29))
        assert length == pytest.approx(dist[29, 29]) or (
            math.isinf(length) and math.isinf(dist[29, 29])
        )
        if len(path):
            steps = np.diff(path, axis=0)
            seg = np.where(np.abs(steps).sum(axis=1) == 2, math.sqrt(2), 1.0)
            assert seg.sum() == pytest.approx(length)
            assert passable[path[:, 0], path[:, 1]].all()
            for (i, j), (di, dj) in zip(path[:-1], steps, strict=True):
                if di and dj:
                    assert passable[i + di, j] and passable[i, j + dj]


def test_diagonal_through_a_corner_gap_is_blocked() -> None:
    passable = np.ones((3, 3), bool)
    passable[0, 1] = passable[1, 0] = False
    dist = distance_field(passable, (0, 0))
    assert math.isinf(dist[1, 1])


def test_inflation_is_a_disk() -> None:
    obstacles = np.zeros((9, 9), bool)
    obstacles[4, 4] = True
    inflated = inflate(obstacles, 2.0)
    ii, jj = np.nonzero(inflated)
    assert ((ii - 4) ** 2 + (jj - 4) ** 2 <= 4).all()
    assert inflated.sum() == 13


def test_shortcut_path_keeps_line_of_sight() -> None:
    passable = np.ones((10, 10), bool)
    passable[0:7, 5] = False
    _, length = astar(passable, (1, 1), (1, 8))
    path, _ = astar(passable, (1, 1), (1, 8))
    pts = shortcut_path(passable, path)
    assert len(pts) < len(path)
    assert tuple(pts[0]) == (1.5, 1.5) and tuple(pts[-1]) == (1.5, 8.5)
    assert length > 7


def test_visibility_stops_at_occupied_cells() -> None:
    occupied = np.zeros((10, 10), bool)
    occupied[:, 5] = True
    target = np.array([[4, 8]], np.int64)
    assert not sees_any(occupied, 2.5, 4.5, target, 50.0)
    assert sees_any(occupied, 6.5, 4.5, target, 50.0)
    assert not sees_any(occupied, 6.5, 4.5, target, 1.0)  # out of range
