"""Occupancy-grid environments: ROS map_server maps, images, numpy grids (docs/method.md section 2).

A :class:`GridPlan` is an environment given as a grid instead of a HouseExpo polygon. It plays
the role of :class:`explorer.world.floorplan.FloorPlan` everywhere (``plan_id``,
``segments()``, ``ground_truth()``, ``source_text``), so a grid map runs, logs and replays like
a plan:

- Ground truth on the mapping grid is the source grid resampled with "occupied wins": a
  mapping cell is occupied when any source cell it overlaps is occupied (or unknown, or
  outside the source grid).
- The physical walls (pymunk and the depth camera) are the boundaries between occupied and
  free source cells, merged into maximal straight segments, so holes, pillars, furniture and
  a ring corridor's island are all kept. Each wall sits ``WALL_INSET_M`` inside its occupied
  cell (and runs that much further at both ends), so that a beam hitting a wall ends in a cell
  that the ground truth marks occupied, never on a cell boundary.
- The log keeps the grid itself: :attr:`GridPlan.source_text` is a JSON document holding the
  zlib-compressed, base64-encoded grid and its sha256 (format ``explog.occupancy_grid``).

Grids follow :mod:`explorer.mapping.grid`: row 0 is the bottom row (smallest y). Images are
stored top row first, so loaders flip them.

ROS ``map_server`` YAML keys: ``image``, ``resolution``, ``origin`` ([x, y, yaw]; yaw must be
0), ``negate``, ``occupied_thresh``, ``free_thresh`` and ``mode`` (``trinary`` (default),
``scale`` or ``raw``), read as ``nav2_map_server`` does: for trinary and scale the occupancy
of pixel value v is ``p = (255 - v) / 255`` (``v / 255`` when negated); ``p > occupied_thresh``
is occupied, ``p < free_thresh`` free, anything between unknown. In ``raw`` mode v is the
occupancy in percent (255 = unknown). Unknown cells count as occupied: nothing is explored
there, so only ``free_thresh`` decides a cell (``occupied_thresh`` is read and checked against
it, as map_server does, and otherwise unused).
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from explorer import safe_io
from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry

GRID_FORMAT = "explog.occupancy_grid"
"""Value of the ``format`` key of a grid plan's JSON text."""
GRID_FORMAT_VERSION = 1

WALL_INSET_M = 1e-4
"""How far a physical wall lies inside its occupied cell (see :func:`grid_walls` for its ends)."""

GRID_MAX_CELLS = 40_000_000
"""Largest grid of a grid plan accepted, its source grid and its mapping grid alike (a
200 m x 200 m plan at 0.03 m)."""

MODES = ("trinary", "scale", "raw")


@dataclass(frozen=True, eq=False)
class GridPlan:
    """A validated occupancy-grid environment."""

    plan_id: str
    """Name of the map (the YAML or grid file's stem unless given)."""
    occupied: np.ndarray
    """(H, W) bool source grid, row 0 = bottom; True = occupied or unknown (not explorable)."""
    resolution_m: float
    """Side of one source cell in metres."""
    origin_m: tuple[float, float]
    """World (x, y) of the lower-left corner of the source grid."""
    source_text: str
    """The grid as JSON text (see module doc), for run metadata and replay."""

    @property
    def sha256(self) -> str:
        """sha256 of the packed grid bits (row 0 first), as logged."""
        return _grid_sha256(self.occupied)

    @property
    def bbox_min(self) -> tuple[float, float]:
        return self.origin_m

    @property
    def bbox_max(self) -> tuple[float, float]:
        h, w = self.occupied.shape
        return (
            self.origin_m[0] + w * self.resolution_m,
            self.origin_m[1] + h * self.resolution_m,
        )

    @property
    def area_m2(self) -> float:
        """Free area of the source grid in square metres."""
        return float(np.count_nonzero(~self.occupied)) * self.resolution_m**2

    def segments(self) -> np.ndarray:
        """(N, 4) float64 ``x1, y1, x2, y2`` of every wall (see module doc)."""
        return grid_walls(self.occupied, self.resolution_m, self.origin_m)

    def ground_truth_occupied(self, geometry: GridGeometry) -> np.ndarray:
        """(H, W) bool on ``geometry``: occupied wins over free; outside the source occupied."""
        return resample_occupied(self.occupied, self.resolution_m, self.origin_m, geometry)


def _grid_sha256(occupied: np.ndarray) -> str:
    return hashlib.sha256(np.packbits(np.ascontiguousarray(occupied, bool)).tobytes()).hexdigest()


def grid_plan_json(
    occupied: np.ndarray, resolution_m: float, origin_m: tuple[float, float], plan_id: str
) -> str:
    """The JSON text of a grid plan (one line; keys in a fixed order)."""
    occ = np.ascontiguousarray(occupied, bool)
    packed = zlib.compress(np.packbits(occ).tobytes(), 9)
    doc = {
        "format": GRID_FORMAT,
        "version": GRID_FORMAT_VERSION,
        "id": plan_id,
        "resolution_m": float(resolution_m),
        "origin_m": [float(origin_m[0]), float(origin_m[1])],
        "shape": [int(occ.shape[0]), int(occ.shape[1])],
        "occupied_packbits_zlib_b64": base64.b64encode(packed).decode("ascii"),
        "sha256": _grid_sha256(occ),
    }
    return json.dumps(doc)


def plan_resolution_m(plan_text: str) -> float | None:
    """The cell side of a grid plan's source grid (its JSON text), None for a polygon plan."""
    try:
        data = json.loads(plan_text)
    except ValueError:
        return None
    if not is_grid_document(data):
        return None
    try:
        return float(data["resolution_m"])
    except (KeyError, TypeError, ValueError):
        return None


def resolution_note(plan_text: str, mapping_resolution_m: float) -> str | None:
    """A line for summaries when a grid plan's own resolution differs from the mapping's."""
    plan_res = plan_resolution_m(plan_text)
    if plan_res is None or math.isclose(plan_res, mapping_resolution_m, rel_tol=1e-9):
        return None
    return (
        f"resolution        mapped at {mapping_resolution_m:g} m; the plan's grid is "
        f"{plan_res:g} m (--mapping.resolution-m {plan_res:g} maps at the plan's)"
    )


def is_grid_document(data: Any) -> bool:
    """Whether parsed JSON is a grid plan document (rather than a HouseExpo plan)."""
    return isinstance(data, dict) and data.get("format") == GRID_FORMAT


def make_grid_plan(
    occupied: np.ndarray,
    *,
    resolution_m: float,
    origin_m: tuple[float, float] = (0.0, 0.0),
    plan_id: str = "grid",
    source: str = "<grid>",
) -> GridPlan:
    """Validate a source grid (row 0 = bottom) and build its plan."""
    occ = np.asarray(occupied)
    if occ.ndim != 2 or occ.shape[0] < 3 or occ.shape[1] < 3:
        raise InputError(f"{source}: an occupancy grid must be 2-D and at least 3 x 3 cells")
    if occ.size > GRID_MAX_CELLS:
        raise InputError(f"{source}: a {occ.shape[0]} x {occ.shape[1]} grid is too large")
    if not (isinstance(resolution_m, int | float) and math.isfinite(resolution_m)):
        raise InputError(f"{source}: resolution must be a finite number, got {resolution_m!r}")
    if not 0.005 <= resolution_m <= 1.0:
        raise InputError(f"{source}: resolution {resolution_m} m lies outside [0.005, 1] m")
    ox, oy = (float(origin_m[0]), float(origin_m[1]))
    if not (math.isfinite(ox) and math.isfinite(oy) and abs(ox) < 1e6 and abs(oy) < 1e6):
        raise InputError(f"{source}: origin {origin_m!r} must be finite and within 1e6 m")
    occ = occ.astype(bool)
    if occ.all():
        raise InputError(f"{source}: the grid has no free cell")
    occ = np.ascontiguousarray(occ)
    occ.setflags(write=False)
    text = grid_plan_json(occ, float(resolution_m), (ox, oy), plan_id)
    return GridPlan(plan_id, occ, float(resolution_m), (ox, oy), text)


def parse_grid_document(data: dict[str, Any], text: str, *, source: str) -> GridPlan:
    """A grid plan from its parsed JSON document (checks the stored sha256)."""
    try:
        shape = tuple(int(s) for s in data["shape"])
        res = float(data["resolution_m"])
        origin = (float(data["origin_m"][0]), float(data["origin_m"][1]))
        compressed = base64.b64decode(data["occupied_packbits_zlib_b64"])
        plan_id = str(data["id"])
        sha = str(data["sha256"])
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(f"{source}: malformed occupancy-grid document ({exc})") from None
    if len(shape) != 2 or min(shape) < 3 or shape[0] * shape[1] > GRID_MAX_CELLS:
        raise InputError(f"{source}: bad grid shape {list(shape)}")
    # Inflate no more than the declared grid needs: a small payload may expand to gigabytes.
    packed = safe_io.inflate(compressed, (shape[0] * shape[1] + 7) // 8, source)
    bits = np.unpackbits(np.frombuffer(packed, np.uint8))
    if bits.size < shape[0] * shape[1]:
        raise InputError(f"{source}: the grid data is shorter than its shape {list(shape)}")
    occ = bits[: shape[0] * shape[1]].reshape(shape).astype(bool)
    if _grid_sha256(occ) != sha:
        raise InputError(f"{source}: the grid's sha256 does not match its data (damaged)")
    plan = make_grid_plan(occ, resolution_m=res, origin_m=origin, plan_id=plan_id, source=source)
    if plan.source_text != text:
        # Keep the verbatim text (key order, spacing) for the log.
        plan = GridPlan(plan.plan_id, plan.occupied, plan.resolution_m, plan.origin_m, text)
    return plan


# --- walls -------------------------------------------------------------------------------


def _runs(mask_1d: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where a 1-D bool array is True."""
    d = np.diff(np.concatenate([[0], mask_1d.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def grid_walls(
    occupied: np.ndarray, resolution_m: float, origin_m: tuple[float, float]
) -> np.ndarray:
    """Boundaries between occupied and free cells, merged into maximal straight segments.

    The grid is padded with an occupied border, so free cells on the grid's edge are walled
    in. Each segment lies ``WALL_INSET_M`` inside the occupied side; at a concave corner it runs
    on by as much to meet the next wall, at a convex corner it stops as much short, so corners
    stay closed and no wall reaches into a free cell.
    """
    occ = np.pad(np.asarray(occupied, bool), 1, constant_values=True)
    ox = origin_m[0] - resolution_m
    oy = origin_m[1] - resolution_m
    r = resolution_m
    e = WALL_INSET_M

    def ends(side: np.ndarray, a: int, b: int) -> tuple[float, float]:
        # Where the occupied side goes on past a run's end (a concave corner) the wall runs on
        # by e to meet the perpendicular wall; where it stops (a convex corner) it stops e short.
        lo = a * r + (-e if side[a - 1] else e)
        hi = b * r + (e if side[b] else -e)
        return lo, hi

    segs: list[tuple[float, float, float, float]] = []
    # Horizontal boundaries between rows i and i+1 of the padded grid (y = oy + (i+1)*r).
    for i in range(occ.shape[0] - 1):
        y = oy + (i + 1) * r
        below, above = occ[i], occ[i + 1]
        for a, b in _runs(below & ~above):  # occupied below: the wall sits just below
            lo, hi = ends(below, a, b)
            segs.append((ox + lo, y - e, ox + hi, y - e))
        for a, b in _runs(~below & above):
            lo, hi = ends(above, a, b)
            segs.append((ox + lo, y + e, ox + hi, y + e))
    for j in range(occ.shape[1] - 1):
        x = ox + (j + 1) * r
        left, right = occ[:, j], occ[:, j + 1]
        for a, b in _runs(left & ~right):
            lo, hi = ends(left, a, b)
            segs.append((x - e, oy + lo, x - e, oy + hi))
        for a, b in _runs(~left & right):
            lo, hi = ends(right, a, b)
            segs.append((x + e, oy + lo, x + e, oy + hi))
    return np.asarray(segs, np.float64).reshape(-1, 4)


# --- resampling ----------------------------------------------------------------------------


def resample_occupied(
    occupied: np.ndarray,
    resolution_m: float,
    origin_m: tuple[float, float],
    geometry: GridGeometry,
) -> np.ndarray:
    """Occupancy on ``geometry``: a cell is occupied if any source cell it overlaps is occupied
    or it reaches outside the source grid ("occupied wins")."""
    src = np.asarray(occupied, bool)
    h, w = src.shape
    g = geometry
    # Source cell index range overlapped by each target row / column (touching edges excluded).
    tol = 1e-9 * max(resolution_m, g.resolution_m)
    y0 = g.origin_y_m + np.arange(g.height) * g.resolution_m
    x0 = g.origin_x_m + np.arange(g.width) * g.resolution_m
    r_lo = np.floor((y0 + tol - origin_m[1]) / resolution_m).astype(np.int64)
    r_hi = np.floor((y0 + g.resolution_m - tol - origin_m[1]) / resolution_m).astype(np.int64)
    c_lo = np.floor((x0 + tol - origin_m[0]) / resolution_m).astype(np.int64)
    c_hi = np.floor((x0 + g.resolution_m - tol - origin_m[0]) / resolution_m).astype(np.int64)
    # Prefix sums of free cells turn "all overlapped source cells free" into O(1) per cell.
    free = (~src).astype(np.int64)
    pref = np.zeros((h + 1, w + 1), np.int64)
    pref[1:, 1:] = free.cumsum(0).cumsum(1)
    inside_r = (r_lo >= 0) & (r_hi < h)
    inside_c = (c_lo >= 0) & (c_hi < w)
    rl = np.clip(r_lo, 0, h - 1)[:, None]
    rh = np.clip(r_hi, 0, h - 1)[:, None] + 1
    cl = np.clip(c_lo, 0, w - 1)[None, :]
    ch = np.clip(c_hi, 0, w - 1)[None, :] + 1
    n_free = pref[rh, ch] - pref[rl, ch] - pref[rh, cl] + pref[rl, cl]
    n_cells = (rh - rl) * (ch - cl)
    all_free = (n_free == n_cells) & inside_r[:, None] & inside_c[None, :]
    return ~all_free


# --- loaders --------------------------------------------------------------------------------


def _read_image(path: Path) -> np.ndarray:
    """(H, W) uint8 grey values, top row first."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            # PIL warns (then errors) on a "decompression bomb"; refuse it in one line, before
            # the pixels are decoded, by the grid limit of every other input.
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            opened = Image.open(path)
        with opened:
            img: Image.Image = opened
            w, h = img.size
            if w * h > GRID_MAX_CELLS:
                raise InputError(
                    f"{path}: the image is {w} x {h} pixels, more than the {GRID_MAX_CELLS} "
                    "cells a grid may have"
                )
            if img.mode in ("RGBA", "LA"):
                img = img.convert("RGBA").convert("L")
            elif img.mode != "L":
                img = img.convert("L")
            return np.asarray(img, np.uint8).copy()
    except InputError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise InputError(f"{path}: image too large ({exc})") from None
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable PGM/PNG image ({exc})") from None


def occupancy_from_pixels(
    pixels: np.ndarray, *, negate: bool, free_thresh: float, mode: str
) -> np.ndarray:
    """Source-grid occupancy (True = occupied or unknown) of map_server pixel values: a cell is
    free below ``free_thresh`` (occupied and unknown are not told apart, so map_server's
    ``occupied_thresh`` plays no part)."""
    v = np.asarray(pixels, np.float64)
    if mode == "raw":
        unknown = v == 255
        p = v / 100.0
    else:
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        unknown = np.zeros(v.shape, bool)
    free = (p < free_thresh) & ~unknown
    return ~free


def load_ros_map(path: str | Path) -> GridPlan:
    """A ROS ``map_server`` map (YAML beside a PGM/PNG image) as a grid plan."""
    import yaml

    p = Path(path)
    if not p.exists():
        raise InputError(f"map {safe_io.printable(str(p))} not found; pass a map_server YAML file")
    text = safe_io.read_text(p, "map", limit=safe_io.MAX_YAML_BYTES)
    try:
        meta = safe_io.yaml_safe_load(text, safe_io.printable(str(p)))
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{p}: not valid YAML ({first})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{p}: a map_server YAML file is a mapping of keys")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise InputError(f"{p}: missing key {key!r} (needs image, resolution, origin)")
    mode = str(meta.get("mode", "trinary"))
    if mode not in MODES:
        raise InputError(f"{p}: mode {mode!r} unknown; map_server modes are {', '.join(MODES)}")
    try:
        res = float(meta["resolution"])
        origin = [float(x) for x in meta["origin"]]
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
        negate = bool(int(meta.get("negate", 0)))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{p}: bad value in the map YAML ({exc})") from None
    if len(origin) < 2:
        raise InputError(f"{p}: origin must be [x, y, yaw]")
    if len(origin) > 2 and abs(origin[2]) > 1e-9:
        raise InputError(f"{p}: a rotated map origin (yaw {origin[2]}) is not supported")
    if not 0.0 <= free_t < occ_t <= 1.0:
        raise InputError(f"{p}: need 0 <= free_thresh < occupied_thresh <= 1")
    image = Path(str(meta["image"]))
    if not image.is_absolute():
        image = p.parent / image
    if not image.exists():
        raise InputError(f"{p}: image {image} not found")
    pixels = _read_image(safe_io.regular_file(image, "map image"))
    occ = occupancy_from_pixels(pixels, negate=negate, free_thresh=free_t, mode=mode)[::-1]
    return make_grid_plan(
        occ, resolution_m=res, origin_m=(origin[0], origin[1]), plan_id=p.stem, source=str(p)
    )


# --- normalisation (explog envs import) -------------------------------------------------------


def outside_as_occupied(occupied: np.ndarray) -> np.ndarray:
    """Free space 4-connected to the grid's border becomes occupied (it is outside)."""
    from scipy import ndimage

    free = ~np.asarray(occupied, bool)
    labels, _ = ndimage.label(free)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    outside = np.isin(labels, border[border > 0])
    return np.asarray(occupied, bool) | outside


def _disk(radius: int) -> np.ndarray:
    yy, xx = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    return np.asarray(xx**2 + yy**2 <= radius**2)


def outside_from_border(
    occupied: np.ndarray, *, resolution_m: float = 0.0, close_gaps_m: float | None = None
) -> np.ndarray:
    """``occupied`` with the free space 4-connected to the grid's border made occupied.

    With ``close_gaps_m`` the outline's openings narrower than that are closed first: the flood
    fill runs on the occupied cells grown by half that width (which bridges such an opening),
    and what it reaches is grown back by as much, up to the walls (so the outside is taken
    whole and an opening's cells go with it, sealing it). A flood fill that reaches every free
    cell is an InputError that says so and names ``--close-gaps-m``.
    """
    from scipy import ndimage

    occ = np.asarray(occupied, bool)
    if close_gaps_m is None:
        result = outside_as_occupied(occ)
    else:
        if not close_gaps_m > 0:
            raise InputError(f"--close-gaps-m must be > 0, got {close_gaps_m}")
        disk = _disk(max(1, int(math.ceil(close_gaps_m / 2.0 / resolution_m))))
        grown = ndimage.binary_dilation(occ, structure=disk)
        outside = outside_as_occupied(grown) & ~grown
        result = occ | (ndimage.binary_dilation(outside, structure=disk) & ~occ)
    if (~occ).any() and result.all():
        gaps = (
            f"closing openings up to {close_gaps_m} m did not seal it; pass a larger --close-gaps-m"
            if close_gaps_m is not None
            else "the outline has openings; pass --close-gaps-m W to close openings narrower "
            "than W metres first (e.g. 1.0)"
        )
        raise InputError(
            "--outside-border: the flood fill from the grid's border reached every free cell, "
            f"so nothing would be left inside: {gaps}"
        )
    return result


def drop_slivers(occupied: np.ndarray, resolution_m: float, width_m: float) -> np.ndarray:
    """Free cells that no free disk of diameter ``width_m`` covers become occupied."""
    from scipy import ndimage

    free = ~np.asarray(occupied, bool)
    radius = max(1, int(math.floor(width_m / 2.0 / resolution_m)))
    yy, xx = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    disk = xx**2 + yy**2 <= radius**2
    opened = ndimage.binary_opening(free, structure=disk)
    return ~opened


def keep_component(occupied: np.ndarray, start_ij: tuple[int, int] | None = None) -> np.ndarray:
    """Keep one 8-connected free component (the one holding ``start_ij``, else the largest)."""
    from scipy import ndimage

    free = ~np.asarray(occupied, bool)
    labels, n = ndimage.label(free, structure=np.ones((3, 3), bool))
    if n == 0:
        return np.asarray(occupied, bool)
    if start_ij is not None:
        i, j = start_ij
        if not (0 <= i < free.shape[0] and 0 <= j < free.shape[1]) or labels[i, j] == 0:
            raise InputError(f"start cell {start_ij} is not a free cell of the grid")
        keep = labels[i, j]
    else:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        keep = int(np.argmax(sizes))
    return labels != keep


def write_ros_map(plan: GridPlan, yaml_path: str | Path) -> Path:
    """Write ``plan`` as a map_server pair (trinary PGM beside the YAML); atomic renames."""
    from PIL import Image

    from explorer.io import atomic_path

    out = Path(yaml_path)
    if out.suffix not in (".yaml", ".yml"):
        raise InputError(f"--out {out}: a map_server map is written as a .yaml file")
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: folder {out.parent} does not exist")
    pgm = out.with_suffix(".pgm")
    pixels = np.where(plan.occupied[::-1], 0, 254).astype(np.uint8)
    meta = (
        f"image: {pgm.name}\n"
        f"resolution: {plan.resolution_m!r}\n"
        f"origin: [{plan.origin_m[0]!r}, {plan.origin_m[1]!r}, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )
    try:  # the PGM is renamed first, so the YAML never names a missing image
        with atomic_path(out, make_parents=False) as tmp_yaml:
            with atomic_path(pgm, make_parents=False) as tmp_pgm:
                Image.fromarray(pixels, mode="L").save(tmp_pgm, format="PPM")
            tmp_yaml.write_text(meta, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write the map ({exc.strerror})") from None
    return out


def load_grid_source(
    path: str | Path,
    *,
    resolution_m: float | None = None,
    free_value: float | None = None,
    occupied_value: float | None = None,
    origin_m: tuple[float, float] = (0.0, 0.0),
) -> GridPlan:
    """Any supported grid: a map_server YAML, a PGM/PNG image, or a ``.npy`` array.

    Images: dark = occupied (map_server trinary thresholds); ``.npy``: cells equal to
    ``free_value`` are free, everything else (``occupied_value`` or unknown) occupied. Images
    and arrays need ``resolution_m``.
    """
    p = Path(path)
    if not p.is_file():
        raise safe_io.missing_file(p, "map")
    suffix = p.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_ros_map(p)
    if resolution_m is None:
        raise InputError(f"{p}: an image or array grid needs --resolution-m")
    if suffix in (".png", ".pgm", ".ppm"):
        pixels = _read_image(p)
        occ = occupancy_from_pixels(pixels, negate=False, free_thresh=0.196, mode="trinary")[::-1]
    elif suffix == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise InputError(f"{p}: not a readable .npy array ({exc})") from None
        if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.number):
            raise InputError(f"{p}: expected a 2-D numeric array, got {arr.dtype} {arr.shape}")
        fv = 254 if free_value is None else free_value
        occ = arr != fv
        if occupied_value is not None and not np.any(arr == occupied_value):
            raise InputError(f"{p}: no cell has the occupied value {occupied_value}")
        occ = occ[::-1]  # row 0 of a stored grid is its top row, as in an image
    else:
        raise InputError(f"{p}: unknown grid format {suffix!r} (use .yaml, .png, .pgm or .npy)")
    return make_grid_plan(
        occ, resolution_m=float(resolution_m), origin_m=origin_m, plan_id=p.stem, source=str(p)
    )
