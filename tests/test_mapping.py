"""Exact traversal and the inverse sensor model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from explorer.config import MappingConfig
from explorer.mapping.grid import GridGeometry
from explorer.mapping.occupancy import OccupancyMap
from explorer.mapping.raycast import beam_angles, traverse_py


def _brute_force_cells(u0: float, v0: float, yaw: float, max_t: float, shape) -> list:
    """Cells under densely sampled points of the ray, consecutive duplicates removed."""
    out: list[tuple[int, int]] = []
    for t in np.linspace(0.0, max_t, 200_001)[:-1]:
        c = (int(math.floor(v0 + t * math.sin(yaw))), int(math.floor(u0 + t * math.cos(yaw))))
        if not (0 <= c[0] < shape[0] and 0 <= c[1] < shape[1]):
            break
        if not out or out[-1] != c:
            out.append(c)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_traversal_matches_dense_sampling(seed: int) -> None:
    rng = np.random.default_rng(seed)
    u0, v0 = rng.uniform(5, 15, 2)
    yaw = rng.uniform(-math.pi, math.pi)
    max_t = rng.uniform(3, 12)
    cells = [tuple(c) for c in traverse_py(u0, v0, yaw, max_t, (20, 20))]
    expected = _brute_force_cells(u0, v0, yaw, max_t, (20, 20))
    assert cells == expected
    assert len(set(cells)) == len(cells)  # each cell once per beam


def test_traversal_stops_at_grid_edge() -> None:
    cells = traverse_py(1.5, 1.5, math.pi, 10.0, (5, 5))
    assert [tuple(c) for c in cells] == [(1, 1), (1, 0)]


def test_beam_angles_are_bin_centres() -> None:
    a = beam_angles(0.0, math.pi / 2, 90)
    assert a[0] == pytest.approx(-math.pi / 4 + math.pi / 360)
    assert np.diff(a) == pytest.approx(np.full(89, math.pi / 180))


def _map() -> OccupancyMap:
    return OccupancyMap(GridGeometry(0.0, 0.0, 0.1, 10, 20), MappingConfig())


def test_hit_updates_free_then_occupied() -> None:
    m = _map()
    cfg = m.config
    # Beam along +x from the centre of cell (5, 0), hitting at 1.0 m: cells 0..9 free, 10 hit.
    m.integrate_scan(0.05, 0.55, np.array([0.0]), np.array([1.0]), np.array([True]), max_range_m=5)
    row = m.log_odds[5]
    assert np.allclose(row[:10], np.float32(cfg.l_miss))
    assert row[10] == pytest.approx(cfg.l_hit, rel=1e-6)
    assert not m.observed[5, 11:].any() and m.observed[5, :11].all()
    assert m.observed.sum() == 11


def test_max_range_reading_updates_free_only() -> None:
    m = _map()
    m.integrate_scan(
        0.05, 0.55, np.array([0.0]), np.array([1.5]), np.array([False]), max_range_m=1.5
    )
    assert (m.log_odds[m.observed] < 0).all()
    # Cells entered before 1.5 m: columns 0..15 (column 15 is entered at 1.45 m).
    assert m.observed[5].sum() == 16


def test_log_odds_clamped_to_octomap_limits() -> None:
    m = _map()
    cfg = m.config
    for _ in range(50):
        m.integrate_scan(
            0.05, 0.55, np.array([0.0]), np.array([1.0]), np.array([True]), max_range_m=5
        )
    assert m.log_odds[5, 0] == pytest.approx(cfg.l_min, rel=1e-6)
    assert m.log_odds[5, 10] == pytest.approx(cfg.l_max, rel=1e-6)
    assert m.log_odds.min() >= np.float32(cfg.l_min) and m.log_odds.max() <= np.float32(cfg.l_max)


def test_unknown_is_tracked_explicitly() -> None:
    m = _map()
    cfg = m.config
    assert m.unknown.all()
    assert (m.probabilities() == 0.5).all()
    m.mark_free_disk(1.0, 0.5, 0.2)
    assert m.free.sum() == m.observed.sum() > 0
    assert np.isclose(cfg.delta_occ, 0.7 / 0.3) and np.isclose(cfg.delta_free, 0.4 / 0.6)
