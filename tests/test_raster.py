"""Ground-truth rasterisation: thin walls survive, the naive cell-centre fill would lose them."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry
from explorer.world.floorplan import FloorPlan, load_plan, parse_plan
from explorer.world.raster import fill_polygon, mark_segments, rasterize

DATA = Path(__file__).parent / "data"
PLANS = [
    DATA / "0004d52d1aeeb8ae6de39d6bd993e992.json",
    DATA / "0a1b29dba355df2ab02630133187bfab.json",
]
ENVS = sorted((Path(__file__).parents[1] / "datasets" / "environments").glob("env*.json"))


def _plan(verts: list[list[float]], plan_id: str = "hand") -> FloorPlan:
    v = np.array(verts)
    d = {
        "verts": verts,
        "id": plan_id,
        "room_category": {},
        "room_num": 1,
        "bbox": {"min": v.min(0).tolist(), "max": v.max(0).tolist()},
    }
    return parse_plan(json.dumps(d))


def _cells(g: GridGeometry, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ij = np.floor((pts - [g.origin_x_m, g.origin_y_m]) / g.resolution_m).astype(int)
    return ij[:, 1], ij[:, 0]


def _inside(seg: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Exact even-odd point-in-polygon for points (M, 2), independent of the module."""
    x, y = pts[:, 0:1], pts[:, 1:2]
    x1, y1, x2, y2 = (seg[None, :, k] for k in range(4))
    crossing = (y1 <= y) != (y2 <= y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_int = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return (np.sum(crossing & (x_int > x), axis=1) % 2) == 1


def interior_walls(plan: FloorPlan) -> list[tuple[int, float, np.ndarray]]:
    """Edges (>= 0.3 m) that are one face of an interior wall: walking outward across the
    edge reaches the inside of the polygon again within 0.3 m. Returns (edge, wall thickness,
    outward unit normal)."""
    seg = plan.segments()
    ccw = np.sum(seg[:, 0] * seg[:, 3] - seg[:, 2] * seg[:, 1]) > 0
    d = seg[:, 2:] - seg[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    t = d / length[:, None]
    n_out = np.stack([t[:, 1], -t[:, 0]], 1) * (1 if ccw else -1)
    out = []
    for k in np.nonzero(length >= 0.3)[0]:
        mid = (seg[k, :2] + seg[k, 2:]) / 2
        ds = np.arange(0.02, 0.3, 0.01)
        hit = _inside(seg, mid + ds[:, None] * n_out[k])
        if hit.any():
            out.append((int(k), float(ds[np.argmax(hit)]), n_out[k]))
    return out


def wall_failures(plan: FloorPlan, occupied: np.ndarray, g: GridGeometry) -> tuple[int, int]:
    """(walls with a free cell on an edge sample point, walls a straight line crosses through
    free cells only) over the plan's interior walls."""
    seg = plan.segments()
    on_edge = crossable = 0
    for k, thick, n in interior_walls(plan):
        s = np.linspace(0.0, 1.0, 50)[1:-1, None]
        pts = seg[k, :2] + s * (seg[k, 2:] - seg[k, :2])
        on_edge += int(not occupied[_cells(g, pts)].all())
        across = np.linspace(-0.25, thick + 0.25, 80)[:, None]
        crossable += int(any(not occupied[_cells(g, p + across * n)].any() for p in pts[::4]))
    return on_edge, crossable


@pytest.mark.parametrize("path", PLANS, ids=lambda p: p.stem[:8])
def test_real_plan_keeps_every_interior_wall(path: Path) -> None:
    plan = load_plan(path)
    gt = rasterize(plan)
    g = gt.geometry
    walls = interior_walls(plan)
    assert len(walls) >= 20  # both plans have many notch faces; the check is not vacuous
    assert wall_failures(plan, gt.occupied, g) == (0, 0)
    # The wall separates rooms: somewhere along each wall face there is a free cell within
    # 0.1-0.6 m on both sides (a single probe can land in a T-junction or a wedge).
    seg = plan.segments()
    near = np.linspace(0.1, 0.6, 11)[:, None]
    for k, thick, n in walls:
        both = False
        for s in np.linspace(0.1, 0.9, 9):
            p = seg[k, :2] + s * (seg[k, 2:] - seg[k, :2])
            inner = gt.free[_cells(g, p - near * n)].any()
            outer = gt.free[_cells(g, p + (thick + near) * n)].any()
            both = both or (inner and outer)
        assert both, f"edge {k} has no free cell on one of its sides"


def test_naive_centre_fill_fails_the_same_wall_check() -> None:
    results = {}
    for path in PLANS:
        plan = load_plan(path)
        g = rasterize(plan).geometry
        results[path.stem[:8]] = wall_failures(plan, ~fill_polygon(plan, g), g)
    # Naive fill leaves free cells on wall edges in about half the walls of each plan, and
    # in the larger plan one wall becomes crossable through free cells only.
    assert all(on_edge >= 10 for on_edge, _ in results.values()), results
    assert results["0a1b29db"][1] >= 1, results


def test_wall_thinner_than_a_cell_separates_rooms() -> None:
    # Two 1 m rooms joined at the bottom, split by a 0.02 m notch that no cell centre hits.
    plan = _plan(
        [[0, 0], [0, 1], [1.03, 1], [1.03, 0.3], [1.05, 0.3], [1.05, 1], [2.05, 1], [2.05, 0]]
    )
    gt = rasterize(plan, margin_m=0.55)  # origin -0.55: centres at x = 1.0 and 1.1
    naive_free = fill_polygon(plan, gt.geometry)
    g = gt.geometry
    for y in (0.5, 0.6, 0.7, 0.8, 0.9):  # cell-centre rows beside the notch
        rows, cols = _cells(g, np.array([[0.5, y], [1.5, y]]))
        row, between = int(rows[0]), slice(int(cols[0]), int(cols[1]) + 1)
        assert naive_free[row, between].all()  # the naive raster has no wall in this row
        assert gt.occupied[row, between].any()
        assert gt.free[row, int(cols[0])] and gt.free[row, int(cols[1])]
    # Below the notch (y < 0.3) the rooms stay connected through free cells.
    rows, cols = _cells(g, np.array([[0.5, 0.2], [1.5, 0.2]]))
    assert gt.free[int(rows[0]), int(cols[0]) : int(cols[1]) + 1].all()


def test_hand_square_grid_and_cells() -> None:
    plan = _plan([[0, 0], [0, 1], [1, 1], [1, 0]])
    gt = rasterize(plan, resolution_m=0.1, margin_m=0.55)
    g = gt.geometry
    assert (g.origin_x_m, g.origin_y_m, g.height, g.width) == (-0.55, -0.55, 21, 21)
    # Edges at u = 5.5 and 15.5 mark columns/rows 5 and 15; cells 6..14 are free.
    expected = np.zeros((21, 21), bool)
    expected[6:15, 6:15] = True
    np.testing.assert_array_equal(gt.free, expected)
    assert gt.occupied.dtype == np.bool_ and gt.occupied.shape == g.shape


def test_mark_segments_supercover_diagonal() -> None:
    g = GridGeometry(origin_x_m=0.0, origin_y_m=0.0, resolution_m=1.0, height=4, width=4)
    marked = mark_segments(np.array([[0.5, 0.2, 3.5, 1.9]]), g)
    # Hand-traced: it crosses x = 1, 2, 3 at y = 0.48, 1.05, 1.62 and y = 1 at x = 1.91.
    expected = np.zeros((4, 4), bool)
    expected[0, 0] = expected[0, 1] = expected[1, 1] = expected[1, 2] = expected[1, 3] = True
    np.testing.assert_array_equal(marked, expected)


@pytest.mark.parametrize("path", PLANS + ENVS, ids=lambda p: p.stem[:8])
def test_every_edge_cell_occupied_and_free_inside(path: Path) -> None:
    plan = load_plan(path)
    gt = rasterize(plan)
    g = gt.geometry
    seg = plan.segments()
    s = np.linspace(0.0, 1.0, 200)[:, None, None]
    pts = (seg[None, :, :2] + s * (seg[None, :, 2:] - seg[None, :, :2])).reshape(-1, 2)
    assert gt.occupied[_cells(g, pts)].all()
    # Free cells have their centre inside the polygon, and the margin is all occupied.
    i, j = np.nonzero(gt.free)
    centres = np.stack(
        [g.origin_x_m + (j + 0.5) * g.resolution_m, g.origin_y_m + (i + 0.5) * g.resolution_m], 1
    )
    assert _inside(seg, centres).all()
    assert gt.occupied[:5].all() and gt.occupied[-5:].all()
    assert gt.occupied[:, :5].all() and gt.occupied[:, -5:].all()
    assert gt.free.sum() * g.resolution_m**2 > 0.8 * plan.area_m2 - 0.1 * plan_perimeter(plan)


def plan_perimeter(plan: FloorPlan) -> float:
    d = plan.segments()
    return float(np.hypot(d[:, 2] - d[:, 0], d[:, 3] - d[:, 1]).sum())


def test_bad_resolution_margin_and_no_free_cell() -> None:
    plan = load_plan(PLANS[0])
    for res in (0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(InputError, match="resolution_m"):
            rasterize(plan, resolution_m=res)
    with pytest.raises(InputError, match="margin_m"):
        rasterize(plan, margin_m=-1.0)
    with pytest.raises(InputError, match="too large"):
        rasterize(plan, resolution_m=1e-4)
    sliver = _plan([[0, 0], [0, 0.05], [3, 0.05], [3, 0]], plan_id="sliver")
    with pytest.raises(InputError, match="no free cell"):
        rasterize(sliver)


def test_rasterize_is_fast() -> None:
    plans = [load_plan(p) for p in PLANS + ENVS]
    rasterize(plans[0])  # compile / load the cached kernel
    start = time.perf_counter()
    for plan in plans:
        rasterize(plan)
    assert time.perf_counter() - start < 1.0
