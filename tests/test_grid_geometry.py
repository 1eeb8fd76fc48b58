"""GridGeometry: the one source of world <-> cell conversions, lengths in cells, ray buffers."""

from __future__ import annotations

import math

import numpy as np

from explorer.mapping.grid import GridGeometry, ray_buffer_len
from explorer.mapping.raycast import max_cells, traverse_py

G = GridGeometry(origin_x_m=-1.25, origin_y_m=0.5, resolution_m=0.1, height=40, width=60)


def test_array_conversions_agree_with_the_scalar_ones() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform([-1.5, 0.2], [5.0, 4.8], size=(200, 2))
    uv = G.world_to_uv_array(xy)
    ii, jj = G.world_to_cells(xy[:, 0], xy[:, 1])
    for k, (x, y) in enumerate(xy):
        assert (uv[k, 0], uv[k, 1]) == G.world_to_cell_uv(x, y)
        assert (ii[k], jj[k]) == G.world_to_cell(x, y)
    cx, cy = G.cell_centers_m(ii, jj)
    for k in range(len(xy)):
        assert (cx[k], cy[k]) == G.cell_center_m(ii[k], jj[k])
    # the centre of a point's cell is within half a cell of it, and maps back to that cell
    assert np.all(np.abs(cx - xy[:, 0]) <= 0.05 + 1e-12)
    assert np.all(np.abs(cy - xy[:, 1]) <= 0.05 + 1e-12)
    assert np.array_equal(np.stack(G.world_to_cells(cx, cy)), np.stack([ii, jj]))
    back = np.stack(G.uv_to_world(uv[:, 0], uv[:, 1]), axis=1)
    assert np.allclose(back, xy, atol=1e-12)
    inside = G.inside(ii, jj)
    assert inside.any() and not inside.all()
    assert np.array_equal(inside, (ii >= 0) & (ii < 40) & (jj >= 0) & (jj < 60))


def test_lengths_and_extent() -> None:
    assert G.cells(5.0) == 5.0 / 0.1 and G.metres(G.cells(2.5)) == 2.5
    assert G.extent_m == (60 * 0.1, 40 * 0.1)


def test_ray_buffer_holds_every_traversal_and_the_kernels_use_the_same_length() -> None:
    rng = np.random.default_rng(1)
    for _ in range(300):
        max_t = float(rng.uniform(0.1, 30.0))
        u0, v0 = rng.uniform(0.0, 1.0, 2) + 40.0
        n = len(traverse_py(u0, v0, float(rng.uniform(-math.pi, math.pi)), max_t, (100, 100)))
        assert n <= ray_buffer_len(max_t)
        assert max_cells(max_t) == ray_buffer_len(max_t)  # the jitted twin, same formula
    assert G.ray_buffer_len(5.0) == ray_buffer_len(50.0)
