"""Foxglove display messages: planned path, frontiers, viewpoints, the camera's field of view
and the prediction layers (the robot pose and ``/tf`` at every scan and step are
:func:`recorder.wire.pose_in_frame_bytes` and :func:`recorder.wire.frame_transform_bytes`).

These are for viewers (Foxglove, ``rerun mcap convert``); the exact values live in the
``explog.*`` messages. Display coordinates are rounded to float32 precision, which keeps
the low mantissa bytes zero and lets zstd compress the scene messages well. The many small
primitives (arrows, cell segments, path poses) are encoded in bulk by :mod:`recorder.wire`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from explorer.mapping.grid import GridGeometry
from explorer.records import StepRecord
from recorder.codec import display_grid, set_timestamp
from recorder.topics import FRAME_ID, ROBOT_FRAME_ID, SENSOR_FRAME_ID
from recorder.wire import Layout, Spec

# Ten well-separated categorical colours (frontier f gets PALETTE[f % 10]), RGB 0-1.
PALETTE = np.array(
    [
        [0.12, 0.47, 0.71],
        [1.00, 0.50, 0.05],
        [0.17, 0.63, 0.17],
        [0.84, 0.15, 0.16],
        [0.58, 0.40, 0.74],
        [0.55, 0.34, 0.29],
        [0.89, 0.47, 0.76],
        [0.50, 0.50, 0.50],
        [0.74, 0.74, 0.13],
        [0.09, 0.75, 0.81],
    ]
)
# Anchors of a viridis-like ramp for values (low = purple, high = yellow), RGB 0-1.
_RAMP = np.array(
    [[0.267, 0.005, 0.329], [0.231, 0.322, 0.545], [0.129, 0.569, 0.549], [0.369, 0.788, 0.384]]
    + [[0.993, 0.906, 0.144]]
)


def value_colors(values: np.ndarray) -> np.ndarray:
    """(V, 3) RGB in [0, 1] for values normalised to their own [min, max] (all equal -> middle)."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return np.zeros((0, 3))
    finite = np.isfinite(v)
    lo = float(v[finite].min()) if finite.any() else 0.0
    hi = float(v[finite].max()) if finite.any() else 0.0
    t = np.full(v.shape, 0.5) if hi <= lo else (np.where(finite, v, lo) - lo) / (hi - lo)
    x = np.clip(t, 0.0, 1.0) * (len(_RAMP) - 1)
    k = np.minimum(x.astype(int), len(_RAMP) - 2)
    w = (x - k)[:, None]
    return np.asarray((1 - w) * _RAMP[k] + w * _RAMP[k + 1])


def display_metric(values: Mapping[str, np.ndarray], method: str) -> str | None:
    """The metric that colours and orients the viewpoints: the run's method if computed."""
    if method in values:
        return method
    return next(iter(values), None)


def _f32(x: float) -> float:
    return float(np.float32(x))


def _set_pose(out: Any, x: float, y: float, yaw: float, z: float = 0.0) -> None:
    out.position.x, out.position.y, out.position.z = _f32(x), _f32(y), z
    out.orientation.z = _f32(math.sin(yaw / 2.0))
    out.orientation.w = _f32(math.cos(yaw / 2.0))


def _set_color(out: Any, rgb: np.ndarray, alpha: float = 1.0) -> None:
    out.r, out.g, out.b, out.a = _f32(rgb[0]), _f32(rgb[1]), _f32(rgb[2]), alpha


def _round32(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


# foxglove field numbers: Pose {position = 1, orientation = 2}, Vector3/Point3 {x, y, z = 1-3},
# Quaternion {x, y, z, w = 1-4}, Color {r, g, b, a = 1-4}.
_POSE: Spec = [
    (1, [(1, "x"), (2, "y"), (3, "z")]),
    (2, [(1, "qx"), (2, "qy"), (3, "qz"), (4, "qw")]),
]
_COLOR: Spec = [(1, "r"), (2, "g"), (3, "b"), (4, "a")]
_PATH_POSES = Layout(3, _POSE)  # PosesInFrame.poses
_LINE_POINTS = Layout(5, [(1, "x"), (2, "y"), (3, "z")])  # LinePrimitive.points
_LINE_COLORS = Layout(7, _COLOR)  # LinePrimitive.colors, one per point
_SPHERES = Layout(9, [(1, _POSE), (2, [(1, "sx"), (2, "sy"), (3, "sz")]), (3, _COLOR)])
_ARROWS = Layout(  # SceneEntity.arrows: pose, shaft length/diameter, head length/diameter, color
    7, [(1, _POSE), (2, "sl"), (3, "sd"), (4, "hl"), (5, "hd"), (6, _COLOR)]
)


def _pose_columns(x: np.ndarray, y: np.ndarray, z: float, yaw: np.ndarray) -> dict[str, Any]:
    return {
        "x": _round32(x),
        "y": _round32(y),
        "z": z,
        "qx": 0.0,
        "qy": 0.0,
        "qz": _round32(np.sin(yaw / 2)),
        "qw": _round32(np.cos(yaw / 2)),
    }


def path_message(path_xy_m: np.ndarray, ns: int) -> PosesInFrame:
    """Waypoints as poses, each heading towards the next (the last keeps the previous one)."""
    msg = PosesInFrame(frame_id=FRAME_ID)
    set_timestamp(msg.timestamp, ns)
    xy = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    yaw = np.concatenate([yaw, yaw[-1:]]) if len(yaw) else np.zeros(len(xy))
    msg.MergeFromString(_PATH_POSES.encode(len(xy), **_pose_columns(xy[:, 0], xy[:, 1], 0.0, yaw)))
    return msg


def frontiers_message(step: StepRecord, geometry: GridGeometry, ns: int) -> SceneUpdate:
    """One entity: every frontier cell as a square (a thick line list, one colour per frontier)
    and every centroid as a sphere of its frontier's colour."""
    msg = SceneUpdate()
    msg.deletions.add(type=1)  # ALL: the previous step's frontiers are gone
    set_timestamp(msg.deletions[0].timestamp, ns)
    entity = msg.entities.add(frame_id=FRAME_ID, id="frontiers")
    set_timestamp(entity.timestamp, ns)
    res = float(geometry.resolution_m)
    fs = step.frontiers
    cells = np.asarray(fs.cells_ij, dtype=np.float64).reshape(-1, 2)
    x, y = geometry.cell_centers_m(cells[:, 0], cells[:, 1])
    owner = np.repeat(
        np.arange(fs.count), np.diff(np.asarray(fs.offsets, dtype=np.int64)).astype(np.intp)
    )
    # Each cell is one segment of the line list, one cell long, as thick as a cell.
    n = 2 * len(cells)
    rgb = _round32(PALETTE[np.repeat(owner, 2) % len(PALETTE)])
    line = entity.lines.add(type=2, thickness=_f32(res), scale_invariant=False)
    line.pose.orientation.w = 1.0
    seg_x = np.column_stack([x - 0.5 * res, x + 0.5 * res]).ravel()
    line.MergeFromString(_LINE_POINTS.encode(n, x=seg_x, y=np.repeat(y, 2), z=0.01))
    line.MergeFromString(_LINE_COLORS.encode(n, r=rgb[:, 0], g=rgb[:, 1], b=rgb[:, 2], a=1.0))
    cent = np.asarray(fs.centroids_ij, dtype=np.float64).reshape(-1, 2)
    crgb = _round32(PALETTE[np.arange(fs.count) % len(PALETTE)])
    spheres = _SPHERES.encode(
        fs.count,
        **_pose_columns(
            *geometry.cell_centers_m(cent[:, 0], cent[:, 1]),
            0.05,
            np.zeros(fs.count),
        ),
        sx=0.2,
        sy=0.2,
        sz=0.2,
        r=crgb[:, 0],
        g=crgb[:, 1],
        b=crgb[:, 2],
        a=1.0,
    )
    entity.MergeFromString(spheres)
    return msg


def viewpoints_message(step: StepRecord, method: str, n_yaws: int, ns: int) -> SceneUpdate:
    """All kept viewpoints as arrows at their best yaw, coloured by the method's metric value;
    the chosen goal as a red sphere."""
    msg = SceneUpdate()
    msg.deletions.add(type=1)
    set_timestamp(msg.deletions[0].timestamp, ns)
    vps = step.viewpoints
    entity = msg.entities.add(frame_id=FRAME_ID, id="viewpoints")
    set_timestamp(entity.timestamp, ns)
    metric = display_metric(vps.values, method)
    if metric is not None:
        entity.metadata.add(key="metric", value=metric)
    n = vps.count
    values = vps.values[metric] if metric is not None else np.zeros(n)
    yaw_index = vps.yaw_index.get(metric) if metric is not None else None
    yaw = (
        np.zeros(n) if yaw_index is None else 2 * np.pi * np.asarray(yaw_index, np.float64) / n_yaws
    )
    xy = np.asarray(vps.xy_m, dtype=np.float64).reshape(-1, 2)
    rgb = _round32(value_colors(values))
    arrows = _ARROWS.encode(
        n,
        **_pose_columns(xy[:, 0], xy[:, 1], 0.02, yaw),
        sl=0.25,
        sd=0.03,
        hl=0.1,
        hd=0.08,
        r=rgb[:, 0],
        g=rgb[:, 1],
        b=rgb[:, 2],
        a=1.0,
    )
    entity.MergeFromString(arrows)
    if step.goal is not None:
        goal = msg.entities.add(frame_id=FRAME_ID, id="goal")
        set_timestamp(goal.timestamp, ns)
        sphere = goal.spheres.add()
        _set_pose(sphere.pose, step.goal.pose.x_m, step.goal.pose.y_m, step.goal.pose.yaw_rad, 0.1)
        sphere.size.x = sphere.size.y = sphere.size.z = 0.3
        _set_color(sphere.color, np.array([1.0, 0.0, 0.0]))
    return msg


VARIANCE_TOP = 0.25
"""Top of the variance colour scale: a Bernoulli variance is at most 1/4."""
VARIANCE_FLOOR = 1e-4
"""Bottom of the variance colour scale (smaller variances share its colour)."""
VARIANCE_SCALE = "log10 variance, 1e-4 to 0.25"
"""The variance display scale, as the viewers name it. Fixed for every run, so that colours
compare across runs; logarithmic, because MC-dropout variances spread over decades (in a PI_m
run on env1 the predicted cells' 1st-99th percentiles are about 1e-4 to 2e-2: on a linear
scale to 0.25, 90% of them used the bottom 4% of the ramp)."""
OCCUPANCY_SCALE = "occupancy probability 0 to 1, predicted cells only"
"""The predicted-occupancy display scale, as the viewers name it."""
_LOG_FLOOR, _LOG_TOP = math.log10(VARIANCE_FLOOR), math.log10(VARIANCE_TOP)


def variance_scale(variance: np.ndarray) -> np.ndarray:
    """Variance on the display scale :data:`VARIANCE_SCALE`: 0 at or below the floor, 1 at the
    Bernoulli maximum, log10 in between."""
    v = np.maximum(np.asarray(variance, dtype=np.float64), VARIANCE_FLOOR)
    return np.clip((np.log10(v) - _LOG_FLOOR) / (_LOG_TOP - _LOG_FLOOR), 0.0, 1.0)


def prediction_display(step: StepRecord, shape: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """(mean, variance, shown), each (H, W): the prediction map's layers where it differs from
    the map (unknown cells inside a frontier's area; docs/method.md section 6), ``shown`` True
    there. Only those cells are ever stored, so a replay shows the same."""
    assert step.prediction is not None
    merged = step.prediction.on_grid(shape)
    shown = (merged.count > 0) & ~np.asarray(step.observed, dtype=bool)
    return np.where(shown, merged.mean, 0.0), np.where(shown, merged.variance, 0.0), shown


def _ramp_u8(t: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 viridis-like colours of t in [0, 1]."""
    flat = np.clip(np.asarray(t, dtype=np.float64).ravel(), 0.0, 1.0)
    rgb = value_colors(np.concatenate([[0.0, 1.0], flat]))[2:]
    return np.asarray(np.rint(255 * rgb), np.uint8).reshape(*np.shape(t), 3)


def _bounding_box(mask: np.ndarray) -> tuple[slice, slice]:
    """Rows and columns of the smallest box holding every True cell (one cell if none)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return slice(0, 1), slice(0, 1)
    return slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)


@dataclass(frozen=True)
class PredictionLayers:
    """The prediction as the viewers draw it, on the bounding box of the predicted cells.

    Predicted cells are coloured on the viridis-like ramp (the map is drawn in greys, so the
    two never look alike) and every other cell is transparent, so the map shows through.
    """

    first_ij: tuple[int, int]  # map (row, col) of the box's [0, 0] cell
    shown: np.ndarray  # (h, w) bool, the predicted cells
    occupancy_pct: np.ndarray  # (h, w) uint8, predicted occupancy in steps of 2 (0-100)
    variance_u8: np.ndarray  # (h, w) uint8, 4 x round(63 x variance_scale(variance)): 0-252
    mean_rgba: np.ndarray  # (h, w, 4) uint8
    variance_rgba: np.ndarray  # (h, w, 4) uint8


def prediction_layers(step: StepRecord, shape: tuple[int, int]) -> PredictionLayers:
    mean, variance, shown = prediction_display(step, shape)
    box = _bounding_box(shown)
    mean, variance, shown = mean[box], variance[box], shown[box]
    alpha = np.where(shown, 255, 0).astype(np.uint8)
    pct = (2 * np.rint(50.0 * np.clip(mean, 0.0, 1.0))).astype(np.uint8)
    # 64 levels over 3.4 decades (0.05 decades a level) show the structure; 256 cost twice
    # the bytes of the variance grid for nothing the eye sees.
    level = (4 * np.rint(63.0 * variance_scale(variance))).astype(np.uint8)
    mean_rgba = np.dstack([_ramp_u8(pct / 100.0), alpha])
    var_rgba = np.dstack([_ramp_u8(level / 252.0), alpha])
    for layer in (pct, level, mean_rgba, var_rgba):
        layer[~shown] = 0
    return PredictionLayers(
        (int(box[0].start), int(box[1].start)), shown, pct, level, mean_rgba, var_rgba
    )


def prediction_areas(step: StepRecord, shape: tuple[int, int]) -> list[np.ndarray]:
    """Per frontier the outline of its predicted area (its A x A patch clipped to the map), as
    a closed (5, 2) loop of map (row, col) cell corners, in frontier order."""
    assert step.prediction is not None
    h, w = shape
    out = []
    a_i, a_j = step.prediction.mean.shape[1:]
    for i0, j0 in np.asarray(step.prediction.offsets_ij, dtype=np.int64).reshape(-1, 2):
        r0, r1 = max(int(i0), 0), min(int(i0) + a_i, h)
        c0, c1 = max(int(j0), 0), min(int(j0) + a_j, w)
        out.append(np.array([[r0, c0], [r0, c1], [r1, c1], [r1, c0], [r0, c0]], np.float64))
    return out


def prediction_areas_message(step: StepRecord, geometry: GridGeometry, ns: int) -> SceneUpdate:
    """Each frontier's predicted area (:func:`prediction_areas`) as a closed line strip in its
    frontier's colour (as on ``/planner/frontiers``), one entity, replacing the previous
    step's: it tells predicted cells from observed ones where the colours alone do not."""
    msg = SceneUpdate()
    msg.deletions.add(type=1)  # ALL
    set_timestamp(msg.deletions[0].timestamp, ns)
    entity = msg.entities.add(frame_id=FRAME_ID, id="prediction_areas")
    set_timestamp(entity.timestamp, ns)
    res = float(geometry.resolution_m)
    for f, loop in enumerate(prediction_areas(step, geometry.shape)):
        line = entity.lines.add(type=0, thickness=_f32(0.5 * res), scale_invariant=False)
        line.pose.orientation.w = 1.0
        _set_color(line.color, PALETTE[f % len(PALETTE)])
        x = _round32(geometry.origin_x_m + loop[:, 1] * res)
        y = _round32(geometry.origin_y_m + loop[:, 0] * res)
        line.MergeFromString(_LINE_POINTS.encode(len(loop), x=x, y=y, z=0.03))
    return msg


def prediction_grids(step: StepRecord, geometry: GridGeometry, ns: int) -> tuple[Any, Any]:
    """(mean, variance) as display foxglove.Grids, quantised to uint8 (the exact values are in
    ``/explog/prediction``): ``occupancy_pct`` in steps of 2 (0-100) and ``variance_log``
    (252 x :func:`variance_scale` in steps of 4: log10 variance from 1e-4 to 0.25 in 64
    levels), each on the viridis-like ramp. Each grid covers the bounding box of the
    predicted cells; other cells are transparent, so the map's greys show the observed ones."""
    layers = prediction_layers(step, geometry.shape)
    first = layers.first_ij
    return (
        display_grid(
            {"occupancy_pct": layers.occupancy_pct}, layers.mean_rgba, geometry, ns, first
        ),
        display_grid(
            {"variance_log": layers.variance_u8}, layers.variance_rgba, geometry, ns, first
        ),
    )


def laser_scan_message(ranges_m: np.ndarray, fov_rad: float, ns: int) -> LaserScan:
    """The decision step's scan as a foxglove.LaserScan in ``camera_link``: beam k at
    ``-fov/2 + (k + 0.5) fov/n`` (evenly spaced, first to last beam centre); a beam without a
    return is +inf (as in ROS REP 117)."""
    ranges = np.asarray(ranges_m, dtype=np.float64)
    n = len(ranges)
    msg = LaserScan(frame_id=SENSOR_FRAME_ID)
    set_timestamp(msg.timestamp, ns)
    msg.pose.orientation.w = 1.0
    half = fov_rad / 2 - (0.5 * fov_rad / n if n else 0.0)
    msg.start_angle, msg.end_angle = -half, half
    # float32-rounded like the other display messages (zeros in the low mantissa bytes
    # compress); the exact ranges are in /explog/step.
    shown = np.where(np.isfinite(ranges), ranges, np.inf).astype(np.float32).astype(np.float64)
    msg.ranges.extend(shown.tolist())
    return msg


def fov_message(fov_rad: float, max_range_m: float, radius_m: float, ns: int) -> SceneUpdate:
    """The camera's field of view in ``camera_link`` (a translucent wedge out to the maximum
    range) and the robot's footprint in ``base_link`` (a disc of its radius), both
    frame-locked so that they follow the robot's ``/tf`` between updates."""
    msg = SceneUpdate()
    body = msg.entities.add(frame_id=ROBOT_FRAME_ID, id="footprint", frame_locked=True)
    set_timestamp(body.timestamp, ns)
    disc = body.cylinders.add()
    disc.pose.position.z = 0.05
    disc.pose.orientation.w = 1.0
    disc.size.x = disc.size.y = _f32(2 * radius_m)
    disc.size.z = 0.1
    _set_color(disc.color, np.array([1.0, 0.55, 0.0]), 0.9)
    entity = msg.entities.add(frame_id=SENSOR_FRAME_ID, id="fov", frame_locked=True)
    set_timestamp(entity.timestamp, ns)
    angles = np.linspace(-fov_rad / 2, fov_rad / 2, 9)
    arc = np.column_stack([max_range_m * np.cos(angles), max_range_m * np.sin(angles)])
    fan = entity.triangles.add()
    fan.pose.orientation.w = 1.0
    _set_color(fan.color, np.array([1.0, 0.55, 0.0]), 0.15)
    for a, b in zip(arc[:-1], arc[1:], strict=True):
        for x, y in ((0.0, 0.0), a, b):
            point = fan.points.add()
            point.x, point.y, point.z = _f32(x), _f32(y), 0.02
    outline = entity.lines.add(type=0, thickness=0.02, scale_invariant=False)  # LINE_STRIP
    outline.pose.orientation.w = 1.0
    _set_color(outline.color, np.array([1.0, 0.55, 0.0]), 0.8)
    for x, y in [(0.0, 0.0), *arc, (0.0, 0.0)]:
        point = outline.points.add()
        point.x, point.y, point.z = _f32(x), _f32(y), 0.02
    return msg
