"""Occupancy-grid environments: loaders, resampling, walls, import, and runs on grid maps."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from explog.envfiles import import_grid
from explog.service import load_predictor
from explorer.config import RunConfig
from explorer.env import ExplorationEnv
from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry
from explorer.records import RunSummary
from explorer.rollout import rollout
from explorer.world.floorplan import load_plan, parse_plan
from explorer.world.gridmap import (
    GridPlan,
    grid_walls,
    load_ros_map,
    make_grid_plan,
    occupancy_from_pixels,
    resample_occupied,
)
from explorer.world.raster import rasterize
from tests import grid_maps

GRIDS = grid_maps.GRID_DIR
RING = GRIDS / "ring.yaml"


def test_committed_grids_are_what_the_generator_makes(tmp_path: Path) -> None:
    grid_maps.write_all(tmp_path)
    for name in ("ring.pgm", "two_rooms.png"):
        a = np.asarray(Image.open(GRIDS / name))
        b = np.asarray(Image.open(tmp_path / name))
        assert np.array_equal(a, b), name
    assert np.array_equal(np.load(GRIDS / "kth_office.npy"), np.load(tmp_path / "kth_office.npy"))
    assert (GRIDS / "ring.yaml").read_text() == (tmp_path / "ring.yaml").read_text()


def _ros_pair(tmp_path: Path, pixels: np.ndarray, **meta: object) -> Path:
    Image.fromarray(pixels.astype(np.uint8), mode="L").save(tmp_path / "m.pgm", format="PPM")
    fields = {"image": "m.pgm", "resolution": 0.1, "origin": "[0.0, 0.0, 0.0]", **meta}
    (tmp_path / "m.yaml").write_text("".join(f"{k}: {v}\n" for k, v in fields.items()))
    return tmp_path / "m.yaml"


def test_map_server_modes_and_negate(tmp_path: Path) -> None:
    # Pixel values and their map_server meaning (trinary/scale, not negated):
    # 0 -> p = 1 occupied, 254 -> p ~ 0.004 free, 205 -> p = 0.196 unknown (not < free_thresh).
    v = np.array([[0, 254, 205]], np.float64)
    for mode in ("trinary", "scale"):
        occ = occupancy_from_pixels(v, negate=False, free_thresh=0.196, mode=mode)
        assert occ.tolist() == [[True, False, True]], mode
    neg = occupancy_from_pixels(v, negate=True, free_thresh=0.196, mode="trinary")
    assert neg.tolist() == [[False, True, True]]
    raw = occupancy_from_pixels(
        np.array([[0, 100, 255, 10]]),
        negate=False,
        free_thresh=0.196,
        mode="raw",
    )
    assert raw.tolist() == [[False, True, True, False]]
    # A whole pair through load_plan, image top row = highest y.
    pix = np.full((5, 6), 254, np.uint8)
    pix[0, :] = 0  # top row occupied
    plan = load_plan(_ros_pair(tmp_path, pix, mode="trinary", negate=0))
    assert isinstance(plan, GridPlan)
    assert plan.occupied[-1].all() and not plan.occupied[0].any()  # row 0 = bottom
    assert plan.bbox_max == pytest.approx((0.6, 0.5))


@pytest.mark.parametrize(
    ("meta", "message"),
    [
        ({"mode": "weird"}, "mode"),
        ({"origin": "[0.0, 0.0, 0.5]"}, "rotated"),
        ({"image": "missing.pgm"}, "not found"),
        ({"resolution": "abc"}, "bad value"),
    ],
)
def test_bad_ros_maps_are_input_errors(tmp_path: Path, meta: dict[str, str], message: str) -> None:
    path = _ros_pair(tmp_path, np.full((5, 5), 254), **meta)
    with pytest.raises(InputError, match=message):
        load_ros_map(path)


def test_resampling_occupied_wins() -> None:
    src = np.zeros((8, 8), bool)
    src[3, 5] = True  # one 5 cm cell
    g = GridGeometry(0.0, 0.0, 0.1, 4, 4)
    out = resample_occupied(src, 0.05, (0.0, 0.0), g)
    assert out.sum() == 1 and out[1, 2]
    # Shifted by a quarter target cell: the source cell (x in [0.25, 0.30]) overlaps target
    # columns 2 and 3; columns 0 and 4 reach outside the source grid, so they are occupied.
    g2 = GridGeometry(-0.025, 0.0, 0.1, 4, 5)
    out2 = resample_occupied(src, 0.05, (0.0, 0.0), g2)
    assert out2[1].tolist() == [True, False, True, True, True]
    assert out2[2].tolist() == [True, False, False, False, True]
    # Target cells reaching outside the source grid are occupied.
    g3 = GridGeometry(-0.1, -0.1, 0.1, 6, 6)
    out3 = resample_occupied(np.zeros((8, 8), bool), 0.05, (0.0, 0.0), g3)
    assert out3[0].all() and out3[:, 0].all() and out3[-1].all() and not out3[1:5, 1:5].any()


def test_walls_merge_and_enclose() -> None:
    occ = np.ones((6, 7), bool)
    occ[1:5, 1:6] = False  # a 5 x 4 room
    seg = grid_walls(occ, 0.1, (0.0, 0.0))
    assert len(seg) == 4  # four merged walls, not one per cell edge
    # A free cell on the grid's edge is walled in by the padding.
    occ2 = np.zeros((3, 3), bool)
    assert len(grid_walls(occ2, 0.1, (0.0, 0.0))) == 4


def test_ring_corridor_keeps_its_island() -> None:
    plan = load_plan(RING)
    truth = rasterize(plan, resolution_m=0.1, margin_m=0.5)
    g = truth.geometry

    # The island's centre (a wall between its two rooms) is occupied; the ring around it is
    # free on all four sides.
    def cell(x: float, y: float) -> tuple[int, int]:
        return g.world_to_cell(x - 1.0, y - 2.0)  # ring.yaml's origin is (-1, -2)

    assert truth.occupied[cell(4.5, 4.0)]
    for x, y in ((1.2, 4.0), (7.9, 5.5), (4.0, 1.2), (4.0, 6.8)):
        assert truth.free[cell(x, y)], (x, y)
    # The island's walls exist physically: segments inside the outer box, away from it.
    seg = plan.segments()
    inner = (seg[:, [0, 2]].min(axis=1) > 0.5) & (seg[:, [0, 2]].max(axis=1) < 6.5)
    assert inner.sum() >= 8


@pytest.mark.parametrize("path", [RING, GRIDS / "two_rooms.png"])
def test_every_beam_hit_lands_in_an_occupied_truth_cell(tmp_path: Path, path: Path) -> None:
    if path.suffix == ".png":
        path = tmp_path / "two_rooms.yaml"
        import_grid(GRIDS / "two_rooms.png", path, resolution_m=0.05, outside_border=True)
    base = RunConfig(env_path=str(path))
    cfg = dataclasses.replace(base, sensor=dataclasses.replace(base.sensor, range_noise_std_m=0.0))
    plan = load_plan(path)
    hits = 0
    for seed in range(6):
        env = ExplorationEnv(dataclasses.replace(cfg, seed=seed), plan)
        for _ in range(8):
            env.world.advance(0.0, 0.0, 0.8, 1.0)  # turn in place: new beams each scan
            scan = env.world.scan()
            for a, r in zip(scan.angles_rad[scan.hits], scan.ranges_m[scan.hits], strict=True):
                x = scan.origin_x_m + r * np.cos(a)
                y = scan.origin_y_m + r * np.sin(a)
                i, j = env.geometry.world_to_cell(x, y)
                assert env.truth.occupied[i, j], (seed, x, y)
                hits += 1
    assert hits > 500


def test_grid_document_round_trip_and_damage() -> None:
    plan = load_plan(RING)
    again = parse_plan(plan.source_text, source="log")
    assert isinstance(again, GridPlan)
    assert np.array_equal(again.occupied, plan.occupied) and again.sha256 == plan.sha256
    damaged = plan.source_text.replace(plan.sha256, "0" * 64)
    with pytest.raises(InputError, match="sha256"):
        parse_plan(damaged, source="log")


def test_import_png_and_npy(tmp_path: Path) -> None:
    out = tmp_path / "kth.yaml"
    plan = import_grid(
        GRIDS / "kth_office.npy",
        out,
        resolution_m=0.05,
        free_value=254,
        occupied_value=0,
        outside_border=True,
    )
    loaded = load_plan(out)
    assert isinstance(loaded, GridPlan) and loaded.sha256 == plan.sha256
    # Outside space (free in the .npy) became occupied: about 22 m2 of rooms remain of 42 m2.
    assert 18.0 < plan.area_m2 < 24.0
    with pytest.raises(InputError, match="already exists"):
        import_grid(GRIDS / "kth_office.npy", out, resolution_m=0.05)
    with pytest.raises(InputError, match="resolution"):
        import_grid(GRIDS / "two_rooms.png", tmp_path / "x.yaml")
    # Keeping one component around a start point drops the others.
    two = np.ones((14, 26), bool)
    two[2:12, 2:12] = False  # two 1 m rooms: room for the robot in each
    two[2:12, 14:24] = False
    np.save(tmp_path / "two.npy", np.where(two[::-1], 0, 254))
    kept = import_grid(
        tmp_path / "two.npy", tmp_path / "one.yaml", resolution_m=0.1, start_xy_m=(1.9, 0.7)
    )
    assert kept.area_m2 == pytest.approx(1.0)


def test_slivers_are_dropped() -> None:
    from explorer.world.gridmap import drop_slivers

    occ = np.ones((40, 40), bool)
    occ[5:35, 5:35] = False  # a room
    occ[5:35, 36] = False  # a one-cell slit beside it (behind a wall)
    out = drop_slivers(occ, 0.05, 0.4)
    assert out[:, 36].all() and not out[20, 20]


def test_bad_grid_input_is_one_line_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: [unclosed\n")
    proc = subprocess.run(
        [sys.executable, "-m", "explog", "run", "--env", str(bad), "--out", str(tmp_path / "r")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "YAML" in proc.stderr
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def _explore(path: Path, method: str) -> RunSummary:
    cfg = RunConfig(env_path=str(path), method=method, seed=0)
    predictor = load_predictor(cfg)
    summary = [r for r in rollout(cfg, predictor=predictor) if isinstance(r, RunSummary)][0]
    return summary


@pytest.mark.slow
def test_grid_maps_explore_with_i_n(tmp_path: Path) -> None:
    png = tmp_path / "two_rooms.yaml"
    import_grid(GRIDS / "two_rooms.png", png, resolution_m=0.05, outside_border=True)
    npy = tmp_path / "kth.yaml"
    import_grid(GRIDS / "kth_office.npy", npy, resolution_m=0.05, outside_border=True)
    for path in (RING, png, npy):
        s = _explore(path, "I_n")
        assert s.status == "finished" and s.coverage >= 0.99, (path.name, s)


@pytest.mark.slow
def test_grid_map_explores_with_pi_m(tmp_path: Path) -> None:
    png = tmp_path / "two_rooms.yaml"
    import_grid(GRIDS / "two_rooms.png", png, resolution_m=0.05, outside_border=True)
    s = _explore(png, "PI_m")
    assert s.status == "finished" and s.coverage >= 0.99, s


def test_tiny_grid_plan_validation() -> None:
    with pytest.raises(InputError, match="no free cell"):
        make_grid_plan(np.ones((5, 5), bool), resolution_m=0.1)
    with pytest.raises(InputError, match="resolution"):
        make_grid_plan(np.zeros((5, 5), bool), resolution_m=5.0)
    with pytest.raises(InputError, match="origin"):
        make_grid_plan(np.zeros((5, 5), bool), resolution_m=0.1, origin_m=(1e300, 0.0))
