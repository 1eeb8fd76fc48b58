"""Floor-plan files for ``explog envs``: generate a plan, render its preview, import a grid.

Every file is written atomically (:func:`explorer.io.atomic_write`) and an existing one is
replaced only with ``overwrite``. Bad input is an InputError (one stderr line, exit 2).
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry
from explorer.world.floorplan import FloorPlan, Plan, load_plan, parse_plan, plan_to_json
from explorer.world.generator import generate_plan
from explorer.world.gridmap import (
    GridPlan,
    drop_slivers,
    keep_component,
    load_grid_source,
    make_grid_plan,
    outside_from_border,
    write_ros_map,
)
from explorer.world.raster import GroundTruth, rasterize


def _write_atomic(out: Path, data: bytes, *, overwrite: bool) -> None:
    if out.exists() and not overwrite:
        raise InputError(f"{out} already exists; pass --overwrite to replace it")
    if out.exists() and out.is_dir():
        raise InputError(f"{out} is a directory; pass a file path")
    from explorer.io import atomic_write

    atomic_write(out, data)


def generate_env_file(
    seed: int,
    out: Path,
    *,
    kind: str | None = None,
    width_m: float | None = None,
    height_m: float | None = None,
    n_rooms: int | None = None,
    overwrite: bool = False,
) -> FloorPlan:
    """Generate the plan of ``seed`` and write it as HouseExpo JSON to ``out``."""
    if out.exists() and not overwrite:  # fail before spending time on the plan
        raise InputError(f"{out} already exists; pass --overwrite to replace it")
    plan = generate_plan(seed, kind=kind, width_m=width_m, height_m=height_m, n_rooms=n_rooms)
    text = plan_to_json(plan) + "\n"
    _write_atomic(out, text.encode("utf-8"), overwrite=overwrite)
    plan_read = parse_plan(text, source=str(out))
    assert isinstance(plan_read, FloorPlan)  # generated text is HouseExpo, never a grid
    return plan_read


def render_preview(plan: Plan, gt: GroundTruth, *, dpi: int = 100) -> bytes:
    """PNG bytes: the ground-truth raster, the polygon (or wall segments of a grid map), room
    labels and a 1 m scale bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = gt.geometry
    extent = (
        g.origin_x_m,
        g.origin_x_m + g.width * g.resolution_m,
        g.origin_y_m,
        g.origin_y_m + g.height * g.resolution_m,
    )
    span_x, span_y = extent[1] - extent[0], extent[3] - extent[2]
    scale = 7.0 / max(span_x, span_y)
    fig, ax = plt.subplots(figsize=(max(3.0, span_x * scale), max(3.0, span_y * scale) + 0.5))
    ax.imshow(
        gt.occupied,
        origin="lower",
        extent=extent,
        cmap="Greys",
        vmin=0,
        vmax=1.6,
        interpolation="nearest",
    )
    if isinstance(plan, GridPlan):
        from matplotlib.collections import LineCollection

        seg = plan.segments()
        ax.add_collection(
            LineCollection(list(seg.reshape(-1, 2, 2)), colors="tab:red", linewidths=0.6)
        )
        rooms = f"{len(seg)} wall segments"
    else:
        closed = list(plan.verts) + [plan.verts[0]]
        ax.plot([p[0] for p in closed], [p[1] for p in closed], color="tab:red", lw=0.6)
        for name, boxes in plan.room_category.items():
            for x1, y1, x2, y2 in boxes:
                ax.text(
                    (x1 + x2) / 2,
                    (y1 + y2) / 2,
                    name.replace("_", " "),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="tab:blue",
                )
        rooms = f"{plan.room_num} rooms"
    x0, y0 = extent[0] + 0.15, extent[2] + 0.15
    ax.plot([x0, x0 + 1.0], [y0, y0], color="black", lw=2.5)
    ax.text(x0 + 0.5, y0 + 0.08, "1 m", ha="center", va="bottom", fontsize=7)
    free_m2 = float(gt.free.sum()) * g.resolution_m**2
    ax.set_title(
        f"{plan.plan_id}: {plan.bbox_max[0] - plan.bbox_min[0]:.1f} x "
        f"{plan.bbox_max[1] - plan.bbox_min[1]:.1f} m, {rooms}, "
        f"{free_m2:.0f} m2 free at {g.resolution_m} m",
        fontsize=8,
    )
    ax.set_xlabel("x [m]", fontsize=7)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_aspect("equal")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def preview_env_file(
    plan_path: Path, out: Path, *, resolution_m: float = 0.1, overwrite: bool = False
) -> Path:
    """Render ``plan_path`` (HouseExpo JSON, grid plan or map_server YAML) to a PNG."""
    from recorder.outputs import check_out

    check_out(out, inputs=[plan_path])
    if out.exists() and not overwrite:
        raise InputError(f"{out} already exists; pass --overwrite to replace it")
    plan = load_plan(plan_path)
    gt = rasterize(plan, resolution_m=resolution_m)
    _write_atomic(out, render_preview(plan, gt), overwrite=overwrite)
    return out


def import_grid(source: Path, out: Path, **options: Any) -> GridPlan:
    """Normalise a grid into a map_server pair at ``out`` (:func:`import_grid_report`)."""
    return import_grid_report(source, out, **options)[0]


def import_grid_report(
    source: Path,
    out: Path,
    *,
    resolution_m: float | None = None,
    free_value: float | None = None,
    occupied_value: float | None = None,
    outside_border: bool = False,
    sliver_width_m: float | None = None,
    keep_largest: bool = False,
    start_xy_m: tuple[float, float] | None = None,
    close_gaps_m: float | None = None,
    topic: str = "/map",
    at: str = "last",
    overwrite: bool = False,
    on_note: Callable[[str], None] | None = None,
) -> tuple[GridPlan, str]:
    """Normalise a grid (YAML map, PGM/PNG image, ``.npy``, or a ROS 2 bag's OccupancyGrid on
    ``topic`` at ``at``) into a map_server pair at ``out``; also the line saying how much it
    kept (:func:`kept_line`). Refused when it keeps no room for the robot or under
    :data:`MIN_KEPT_SHARE` of the free-looking cells. ``on_note`` gets what the user should
    know about a source that was read (a bag without CRCs).

    Both files are written under temporary names and renamed when complete (an older pair
    stays whole until then); either one existing needs ``overwrite``; a pair that would
    replace or contain the source (a ``.pgm`` beside ``out`` that is the source image) is
    refused (:func:`recorder.outputs.check_out`)."""
    from recorder.outputs import check_out

    pgm = out.with_suffix(".pgm")
    check_out(out, inputs=[source], also=[pgm])
    for path in (out, pgm):
        if path.is_dir():
            raise InputError(f"{path} is a directory; pass a .yaml file path for --out")
        if path.exists() and not overwrite:
            raise InputError(f"{path} already exists; pass --overwrite to replace it")
    if close_gaps_m is not None and not outside_border:
        raise InputError("--close-gaps-m closes the outline before --outside-border; pass both")
    check_at(at)
    plan = _load_source(
        source,
        resolution_m=resolution_m,
        free_value=free_value,
        occupied_value=occupied_value,
        topic=topic,
        at=at,
        on_note=on_note,
    )
    occ = np.asarray(plan.occupied, bool)
    free_looking = int(np.count_nonzero(~occ))
    if outside_border:
        occ = outside_from_border(occ, resolution_m=plan.resolution_m, close_gaps_m=close_gaps_m)
    if sliver_width_m is not None:
        extent_m = max(occ.shape) * plan.resolution_m
        if not 0 < sliver_width_m <= extent_m:  # refuses NaN and inf too
            raise InputError(
                f"--drop-slivers-m must lie in (0, {extent_m:g}] m (the grid's extent), "
                f"got {sliver_width_m}"
            )
        occ = drop_slivers(occ, plan.resolution_m, sliver_width_m)
    if keep_largest or start_xy_m is not None:
        start_ij = None
        if start_xy_m is not None:
            h, w = occ.shape
            src_grid = GridGeometry(plan.origin_m[0], plan.origin_m[1], plan.resolution_m, h, w)
            start_ij = src_grid.world_to_cell(*start_xy_m)
        occ = keep_component(occ, start_ij)
    _check_kept(
        plan.occupied,
        occ,
        free_looking,
        resolution_m=plan.resolution_m,
        outside_border=outside_border,
        close_gaps_m=close_gaps_m,
    )
    result = make_grid_plan(
        occ,
        resolution_m=plan.resolution_m,
        origin_m=plan.origin_m,
        plan_id=out.stem,
        source=str(source),
    )
    write_ros_map(result, out)
    return result, kept_line(occ, free_looking, plan.resolution_m)


MIN_KEPT_SHARE = 0.1
"""An import that keeps less of the source's free-looking cells than this is refused."""
GAP_WIDTHS_M = (0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
"""The --close-gaps-m widths tried for a suggestion, smallest first."""


def _robot_room_m() -> float:
    from explorer.config import RobotConfig

    robot = RobotConfig()
    return robot.radius_m + robot.start_clearance_m


def has_room(occupied: np.ndarray, resolution_m: float) -> bool:
    """Some free cell lies at least the default robot radius + start clearance from every
    occupied cell (and the grid's edge): a run can start there."""
    from scipy import ndimage

    free = np.pad(~np.asarray(occupied, bool), 1, constant_values=False)
    if not free.any():
        return False
    return bool(ndimage.distance_transform_edt(free).max() * resolution_m >= _robot_room_m())


def kept_line(occupied: np.ndarray, free_looking: int, resolution_m: float) -> str:
    """``A m2 free, P% of the source's B m2 of free-looking cells``."""
    cell = resolution_m**2
    kept = int(np.count_nonzero(~np.asarray(occupied, bool)))
    share = kept / free_looking if free_looking else 0.0
    return (
        f"{kept * cell:.1f} m2 free, {100 * share:.0f}% of the source's "
        f"{free_looking * cell:.1f} m2 of free-looking cells"
    )


def _check_kept(
    source_occupied: np.ndarray,
    occupied: np.ndarray,
    free_looking: int,
    *,
    resolution_m: float,
    outside_border: bool,
    close_gaps_m: float | None,
) -> None:
    """Refuse an import that leaves no room for the robot or keeps under
    :data:`MIN_KEPT_SHARE` of the free-looking cells, naming what to change."""
    kept = int(np.count_nonzero(~occupied))
    room = has_room(occupied, resolution_m)
    if room and free_looking and kept >= MIN_KEPT_SHARE * free_looking:
        return
    what = kept_line(occupied, free_looking, resolution_m)
    why = (
        f"no point has room for the robot (radius + start clearance {_robot_room_m():g} m)"
        if not room
        else f"under {100 * MIN_KEPT_SHARE:.0f}% of the free-looking cells kept"
    )
    fix = "drop --drop-slivers-m, --keep-largest or --start, or check the grid's values"
    if outside_border:
        suggestion: tuple[float, str] | None = None
        src = np.asarray(source_occupied, bool)
        for width in GAP_WIDTHS_M:
            if close_gaps_m is not None and width <= close_gaps_m:
                continue
            try:
                trial = outside_from_border(src, resolution_m=resolution_m, close_gaps_m=width)
            except InputError:
                continue
            n = int(np.count_nonzero(~trial))
            if n >= MIN_KEPT_SHARE * free_looking and has_room(trial, resolution_m):
                suggestion = (width, kept_line(trial, free_looking, resolution_m).split(",")[0])
                break
        fix = "the flood fill from the border leaked in through outline openings; pass " + (
            f"--close-gaps-m {suggestion[0]:g} (keeps {suggestion[1]})"
            if suggestion is not None
            else "a larger --close-gaps-m (none up to 3 m sealed it)"
        )
    raise InputError(f"import would leave {what}: {why}; {fix}")


def check_at(at: str) -> None:
    """``--at``: ``last`` or a finite number of seconds (one InputError line otherwise: a NaN
    compares false with every time, which would read as the last map; a time before the
    bag's first map is refused by the reader, naming it)."""
    if at == "last":
        return
    try:
        when = float(at)
    except ValueError:
        when = math.nan
    if not math.isfinite(when):
        raise InputError(f"--at takes 'last' or a finite number of seconds, got {at!r}")


def _load_source(
    source: Path,
    *,
    resolution_m: float | None,
    free_value: float | None,
    occupied_value: float | None,
    topic: str,
    at: str,
    on_note: Callable[[str], None] | None = None,
) -> GridPlan:
    from recorder.ros2 import is_bag, read_occupancy_grid

    if source.is_dir() and not is_bag(source):
        raise InputError(f"{source} is a directory, not a ROS 2 bag (no metadata.yaml in it)")
    if not is_bag(source):
        return load_grid_source(
            source, resolution_m=resolution_m, free_value=free_value, occupied_value=occupied_value
        )
    grid = read_occupancy_grid(source, topic=topic, at=at)
    if grid.unchecked and on_note is not None:
        on_note(f"{source}: {grid.unchecked}")
    # map_server's trinary reading: free up to 19.6 %, everything else (occupied, unknown,
    # undecided) is not explorable.
    occupied = ~((grid.data >= 0) & (grid.data <= 19))
    return make_grid_plan(
        occupied,
        resolution_m=grid.resolution_m,
        origin_m=grid.origin_m,
        plan_id=source.name,
        source=f"{source} {topic} at {grid.time_s:.3f} s",
    )
