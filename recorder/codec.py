"""Lossless conversion between explorer's records and protobuf messages, both ways.

Arrays travel as raw little-endian bytes with their dtype and shape (:func:`array_to_proto`),
floats as protobuf doubles: decoding what was encoded gives the same bits. The map travels as a
``foxglove.Grid`` whose cells hold the log-odds and the observed flag side by side, so Foxglove
can show it and nothing is duplicated in the step message.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField

from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry
from explorer.records import (
    FrontierSet,
    Goal,
    Pose2D,
    PredictionSet,
    RunStatus,
    RunSummary,
    ScanRecord,
    StepRecord,
    ViewpointSet,
)
from recorder import schema
from recorder.topics import FRAME_ID, MAP_FIELDS

_GRID_TYPES = {
    np.dtype("<f4"): PackedElementField.FLOAT32,
    np.dtype("<f8"): PackedElementField.FLOAT64,
}


def time_ns(sim_time_s: float) -> int:
    """MCAP log time of a simulated time: integer nanoseconds."""
    if not (math.isfinite(sim_time_s) and sim_time_s >= 0):
        raise ValueError(f"simulated time must be finite and >= 0, got {sim_time_s!r}")
    return int(round(sim_time_s * 1e9))


def set_timestamp(stamp: Any, ns: int) -> None:
    stamp.seconds, stamp.nanos = divmod(ns, 1_000_000_000)


def array_to_proto(array: np.ndarray, out: Any) -> None:
    """Fill an ``explog.Array`` with the array's exact bytes (C order, little-endian)."""
    a = np.asarray(array)
    a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    out.dtype = a.dtype.str
    out.shape.extend(int(n) for n in a.shape)
    out.data = a.tobytes()


def array_from_proto(msg: Any) -> np.ndarray:
    """The array of an ``explog.Array``: read-only, same dtype, shape and bytes as written."""
    try:
        dtype = np.dtype(msg.dtype)
        return np.frombuffer(msg.data, dtype=dtype).reshape(tuple(msg.shape))
    except (TypeError, ValueError) as exc:
        raise InputError(f"corrupt array in log ({msg.dtype}, {list(msg.shape)}): {exc}") from None


def _pose_to_proto(pose: Pose2D, out: Any) -> None:
    out.x_m, out.y_m, out.yaw_rad = float(pose.x_m), float(pose.y_m), float(pose.yaw_rad)


def _pose_from_proto(msg: Any) -> Pose2D:
    return Pose2D(x_m=msg.x_m, y_m=msg.y_m, yaw_rad=msg.yaw_rad)


def encode_step(step: StepRecord) -> Any:
    """The ``explog.Step`` message of a decision step (everything but the map and prediction)."""
    msg = schema.Step(step=int(step.step), sim_time_s=float(step.sim_time_s))
    msg.coverage = float(step.coverage)
    _pose_to_proto(step.pose, msg.pose)
    array_to_proto(step.frontiers.cells_ij, msg.frontier_cells_ij)
    array_to_proto(step.frontiers.offsets, msg.frontier_offsets)
    array_to_proto(step.frontiers.centroids_ij, msg.frontier_centroids_ij)
    array_to_proto(step.viewpoints.xy_m, msg.viewpoint_xy_m)
    array_to_proto(step.viewpoints.frontier_index, msg.viewpoint_frontier_index)
    values, yaws = step.viewpoints.values, step.viewpoints.yaw_index
    for name in list(values) + [m for m in yaws if m not in values]:
        entry = msg.metrics.add(metric=name)
        if name in values:
            array_to_proto(values[name], entry.values)
        if name in yaws:
            array_to_proto(yaws[name], entry.yaw_index)
    if step.goal is not None:
        g = step.goal
        msg.goal.frontier_index = int(g.frontier_index)
        msg.goal.viewpoint_index = int(g.viewpoint_index)
        _pose_to_proto(g.pose, msg.goal.pose)
        msg.goal.information = float(g.information)
        msg.goal.path_cost_m = float(g.path_cost_m)
        msg.goal.utility = float(g.utility)
    array_to_proto(step.path_xy_m, msg.path_xy_m)
    msg.has_prediction = step.prediction is not None
    return msg


def encode_grid(step: StepRecord, geometry: GridGeometry, ns: int) -> Grid:
    """The map of a step as a foxglove.Grid: per cell the log-odds, then the observed byte."""
    log_odds = np.asarray(step.log_odds)
    observed = np.asarray(step.observed)
    value_dtype = log_odds.dtype.newbyteorder("<")
    if value_dtype not in _GRID_TYPES:
        raise ValueError(f"StepRecord.log_odds must be float32 (or float64), got {log_odds.dtype}")
    if log_odds.ndim != 2 or observed.shape != log_odds.shape:
        raise ValueError(
            f"log_odds {log_odds.shape} and observed {observed.shape} must be one (H, W) shape"
        )
    height, width = log_odds.shape
    cell = np.empty((height, width), dtype=[("v", value_dtype), ("o", "u1")])
    cell["v"] = log_odds
    cell["o"] = observed.astype(bool)
    grid = Grid(frame_id=FRAME_ID, column_count=width)
    set_timestamp(grid.timestamp, ns)
    grid.pose.position.x = float(geometry.origin_x_m)
    grid.pose.position.y = float(geometry.origin_y_m)
    grid.pose.position.z = 0.0
    grid.pose.orientation.w = 1.0
    grid.cell_size.x = grid.cell_size.y = float(geometry.resolution_m)
    grid.cell_stride = cell.dtype.itemsize
    grid.row_stride = cell.dtype.itemsize * width
    grid.fields.add(name=MAP_FIELDS[0], offset=0, type=_GRID_TYPES[value_dtype])
    grid.fields.add(name=MAP_FIELDS[1], offset=value_dtype.itemsize, type=PackedElementField.UINT8)
    grid.data = cell.tobytes()
    return grid


def decode_grid(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """(log_odds (H, W) float32|float64, observed (H, W) bool) of a /map message."""
    fields = {f.name: f for f in grid.fields}
    types = {v: k for k, v in _GRID_TYPES.items()}
    if set(fields) != set(MAP_FIELDS) or fields["log_odds"].type not in types:
        raise InputError(f"/map message has fields {sorted(fields)}, expected {list(MAP_FIELDS)}")
    width, stride = grid.column_count, grid.cell_stride
    if width == 0 or grid.row_stride != width * stride or len(grid.data) % grid.row_stride:
        raise InputError("/map message has an inconsistent layout (row/cell stride, data size)")
    cell = np.dtype(
        {
            "names": ["v", "o"],
            "formats": [types[fields["log_odds"].type], "u1"],
            "offsets": [fields["log_odds"].offset, fields["observed"].offset],
            "itemsize": stride,
        }
    )
    cells = np.frombuffer(grid.data, dtype=cell).reshape(-1, width)
    return np.ascontiguousarray(cells["v"]), cells["o"].astype(bool)


def encode_prediction(step: int, prediction: PredictionSet) -> Any:
    msg = schema.Prediction(step=int(step))
    array_to_proto(prediction.offsets_ij, msg.offsets_ij)
    array_to_proto(prediction.mean, msg.mean)
    array_to_proto(prediction.variance, msg.variance)
    return msg


def decode_prediction(msg: Any) -> PredictionSet:
    return PredictionSet(
        offsets_ij=array_from_proto(msg.offsets_ij),
        mean=array_from_proto(msg.mean),
        variance=array_from_proto(msg.variance),
    )


def decode_step(
    msg: Any,
    log_odds: np.ndarray,
    observed: np.ndarray,
    prediction: PredictionSet | None,
    timings_s: Mapping[str, float],
) -> StepRecord:
    """Rebuild the StepRecord from its step message and the step's other messages."""
    values = {m.metric: array_from_proto(m.values) for m in msg.metrics if m.HasField("values")}
    yaws = {m.metric: array_from_proto(m.yaw_index) for m in msg.metrics if m.HasField("yaw_index")}
    goal = None
    if msg.HasField("goal"):
        g = msg.goal
        goal = Goal(
            frontier_index=g.frontier_index,
            viewpoint_index=g.viewpoint_index,
            pose=_pose_from_proto(g.pose),
            information=g.information,
            path_cost_m=g.path_cost_m,
            utility=g.utility,
        )
    return StepRecord(
        step=msg.step,
        sim_time_s=msg.sim_time_s,
        coverage=msg.coverage,
        pose=_pose_from_proto(msg.pose),
        log_odds=log_odds,
        observed=observed,
        frontiers=FrontierSet(
            cells_ij=array_from_proto(msg.frontier_cells_ij),
            offsets=array_from_proto(msg.frontier_offsets),
            centroids_ij=array_from_proto(msg.frontier_centroids_ij),
        ),
        viewpoints=ViewpointSet(
            xy_m=array_from_proto(msg.viewpoint_xy_m),
            frontier_index=array_from_proto(msg.viewpoint_frontier_index),
            values=values,
            yaw_index=yaws,
        ),
        goal=goal,
        path_xy_m=array_from_proto(msg.path_xy_m),
        prediction=prediction,
        timings_s=dict(timings_s),
    )


def encode_scan(scan: ScanRecord) -> Any:
    msg = schema.Scan(step=int(scan.step), sim_time_s=float(scan.sim_time_s))
    _pose_to_proto(scan.pose, msg.pose)
    msg.coverage = float(scan.coverage)
    return msg


def decode_scan(msg: Any) -> ScanRecord:
    return ScanRecord(
        sim_time_s=msg.sim_time_s,
        step=msg.step,
        pose=_pose_from_proto(msg.pose),
        coverage=msg.coverage,
    )


def encode_timing(step: int, timings_s: Mapping[str, float]) -> Any:
    msg = schema.Timing(step=int(step))
    for name, seconds in timings_s.items():
        msg.entries.add(name=str(name), seconds=float(seconds))
    return msg


def decode_timing(msg: Any) -> dict[str, float]:
    return {e.name: e.seconds for e in msg.entries}


def encode_status(summary: RunSummary) -> Any:
    """The status message: the summary without its wall time (that goes to /explog/timing)."""
    return schema.Status(
        status=summary.status,
        exploration_time_s=float(summary.exploration_time_s),
        coverage=float(summary.coverage),
        decision_steps=int(summary.decision_steps),
        path_length_m=float(summary.path_length_m),
    )


def decode_status(msg: Any, wall_time_s: float) -> RunSummary:
    return RunSummary(
        status=RunStatus(msg.status),
        exploration_time_s=msg.exploration_time_s,
        coverage=msg.coverage,
        decision_steps=msg.decision_steps,
        path_length_m=msg.path_length_m,
        wall_time_s=wall_time_s,
    )
