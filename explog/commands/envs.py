"""``explog envs generate|preview|import``: procedural floor plans, PNG previews, grid maps
(files, or a ROS 2 bag's OccupancyGrid).

The work is in :mod:`explog.envfiles` (imported when a command runs). Each command writes
atomically and refuses to replace an existing file unless ``--overwrite`` is given. A bad plan
is one stderr line and exit code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, handles_input_errors
from explorer.errors import InputError

KINDS_HELP = "small, medium, corridor, large, nonrect"
"""The generator's layout families (explorer.world.generator.KINDS; a test keeps them equal),
written out so that ``--help`` does not import the generator."""

envs_app = typer.Typer(
    name="envs",
    help="Generate floor plans and render their previews.",
    no_args_is_help=True,
    rich_markup_mode=None,
)
app.add_typer(envs_app, name="envs")


@envs_app.command("generate")
@handles_input_errors
def generate_cmd(
    seed: Annotated[
        int, typer.Option(help="Plan seed (evaluation plans use 1001-1004, training >= 100000).")
    ],
    out: Annotated[Path, typer.Option(help="Output HouseExpo JSON file.")],
    kind: Annotated[
        str | None, typer.Option(help=f"Layout family: {KINDS_HELP} (default: from seed).")
    ] = None,
    width_m: Annotated[
        float | None, typer.Option(help="Footprint width along x in metres (8-25).")
    ] = None,
    height_m: Annotated[
        float | None, typer.Option(help="Footprint height along y in metres (8-25).")
    ] = None,
    n_rooms: Annotated[int | None, typer.Option(help="Target number of rooms (3-12).")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output file.")] = False,
) -> None:
    """Generate a house-like floor plan from a seed and write it as HouseExpo JSON."""
    from explog.envfiles import generate_env_file

    plan = generate_env_file(
        seed,
        out,
        kind=kind,
        width_m=width_m,
        height_m=height_m,
        n_rooms=n_rooms,
        overwrite=overwrite,
    )
    print(
        f"wrote {out}: {plan.plan_id}, {len(plan.verts)} vertices, {plan.room_num} rooms, "
        f"{plan.area_m2:.1f} m2"
    )


@envs_app.command("preview")
@handles_input_errors
def preview_cmd(
    plan: Annotated[Path, typer.Argument(help="HouseExpo JSON plan or map_server YAML.")],
    out: Annotated[Path, typer.Option(help="Output PNG file.")],
    resolution_m: Annotated[float, typer.Option(help="Ground-truth cell side in metres.")] = 0.1,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output file.")] = False,
) -> None:
    """Render a plan's ground-truth raster, outline and rooms to a PNG."""
    from explog.envfiles import preview_env_file

    preview_env_file(plan, out, resolution_m=resolution_m, overwrite=overwrite)
    print(f"wrote {out}")


def _xy(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--start {text!r}: expected X,Y in metres, e.g. 1.5,2.0") from None
    return (x, y)


@envs_app.command("import")
@handles_input_errors
def import_cmd(
    source: Annotated[
        Path,
        typer.Argument(
            help="map_server YAML, PGM/PNG image, .npy grid, or a ROS 2 bag folder (--topic)."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Output map_server YAML (a .pgm is written beside).")],
    resolution_m: Annotated[
        float | None, typer.Option(help="Cell side of an image or .npy grid in metres.")
    ] = None,
    free_value: Annotated[
        float | None, typer.Option(help=".npy: value of free cells (default 254).")
    ] = None,
    occupied_value: Annotated[
        float | None, typer.Option(help=".npy: value of occupied cells (checked to occur).")
    ] = None,
    outside_border: Annotated[
        bool, typer.Option(help="Free space connected to the grid's border is outside.")
    ] = False,
    close_gaps_m: Annotated[
        float | None,
        typer.Option(
            help="With --outside-border: close outline openings narrower than this (metres) "
            "before the flood fill from the border."
        ),
    ] = None,
    topic: Annotated[str, typer.Option(help="Bag: the nav_msgs/OccupancyGrid topic.")] = "/map",
    at: Annotated[
        str, typer.Option(help="Bag: 'last', or seconds after the bag's start (latest before).")
    ] = "last",
    drop_slivers_m: Annotated[
        float | None, typer.Option(help="Drop free slivers narrower than this (e.g. 0.4).")
    ] = None,
    keep_largest: Annotated[
        bool, typer.Option(help="Keep only the largest connected free region.")
    ] = False,
    start: Annotated[
        str | None, typer.Option(help="X,Y in metres: keep only the free region holding it.")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing output file.")] = False,
) -> None:
    """Normalise an occupancy grid into a ROS map_server pair that `explog run --env` takes."""
    from explog.envfiles import import_grid_report

    plan, kept = import_grid_report(
        source,
        out,
        resolution_m=resolution_m,
        free_value=free_value,
        occupied_value=occupied_value,
        outside_border=outside_border,
        sliver_width_m=drop_slivers_m,
        keep_largest=keep_largest,
        start_xy_m=_xy(start),
        close_gaps_m=close_gaps_m,
        topic=topic,
        at=at,
        overwrite=overwrite,
        on_note=lambda line: print(f"note: {line}", file=sys.stderr),
    )
    h, w = plan.occupied.shape
    print(
        f"wrote {out} and {out.with_suffix('.pgm').name}: {w} x {h} cells at "
        f"{plan.resolution_m} m, {kept}, sha256 {plan.sha256[:12]}"
    )
