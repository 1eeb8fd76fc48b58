"""Foxglove display messages: planned path, frontiers and viewpoints (the robot pose at every
scan and step is :func:`recorder.wire.pose_in_frame_bytes`).

These are for viewers (Foxglove, ``rerun mcap convert``); the exact values live in the
``explog.*`` messages. Display coordinates are rounded to float32 precision, which keeps
the low mantissa bytes zero and lets zstd compress the scene messages well. The many small
primitives (arrows, cell segments, path poses) are encoded in bulk by :mod:`recorder.wire`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from explorer.mapping.grid import GridGeometry
from explorer.records import StepRecord
from recorder.codec import set_timestamp
from recorder.topics import FRAME_ID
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
    x = geometry.origin_x_m + (cells[:, 1] + 0.5) * res
    y = geometry.origin_y_m + (cells[:, 0] + 0.5) * res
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
            geometry.origin_x_m + (cent[:, 1] + 0.5) * res,
            geometry.origin_y_m + (cent[:, 0] + 0.5) * res,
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
