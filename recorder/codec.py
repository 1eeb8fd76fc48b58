"""Lossless conversion between explorer's records and protobuf messages, both ways.

Arrays travel as raw little-endian bytes with their dtype and shape (:func:`array_to_proto`),
floats as protobuf doubles: decoding what was encoded gives the same bits. The map travels as a
``foxglove.Grid`` whose cells hold the log-odds and the observed flag side by side, followed by
a display colour (red, green, blue, alpha bytes in ROS map colours) that Foxglove draws as is;
nothing is duplicated in the step message.

The prediction (:func:`encode_prediction`) keeps only the patch cells that the prediction map
reads (docs/method.md section 6): cells inside the map that are unknown in the step's map. Their
float32 mean and variance are stored bit for bit, byte-shuffled (all first bytes, then all
second bytes, ...) so that the chunk's zstd finds the repeated exponent bytes; the other cells
are not stored and read back as NaN.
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
    EndGame,
    FrontierSet,
    Goal,
    GoalEnd,
    Pose2D,
    PredictionSet,
    RunStatus,
    RunSummary,
    ScanRecord,
    StateSnapshot,
    StepRecord,
    StepTimings,
    Termination,
    ViewpointSet,
)
from recorder import schema
from recorder.topics import EPOCH_NS, FRAME_ID, MAP_FIELDS, MAP_VALUE_FIELDS
from recorder.wire import varint

_GRID_TYPES = {
    np.dtype("<f4"): PackedElementField.FLOAT32,
    np.dtype("<f8"): PackedElementField.FLOAT64,
}


def time_ns(sim_time_s: float) -> int:
    """MCAP log time of a simulated time: integer nanoseconds."""
    if not (math.isfinite(sim_time_s) and sim_time_s >= 0):
        raise ValueError(f"simulated time must be finite and >= 0, got {sim_time_s!r}")
    return int(round(sim_time_s * 1e9))


def log_time_ns(sim_time_s: float) -> int:
    """MCAP log time (and foxglove ``timestamp``) of a simulated time: the fixed epoch
    :data:`recorder.topics.EPOCH_NS` plus the simulated time in integer nanoseconds."""
    return EPOCH_NS + time_ns(sim_time_s)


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
    if step.scan_ranges_m is not None:
        array_to_proto(step.scan_ranges_m, msg.scan_ranges_m)
    msg.previous_goal_end = str(step.previous_goal_end)
    msg.relaxed_clearance = bool(step.relaxed_clearance)
    return msg


UNKNOWN_RGBA = (112, 137, 134, 255)
"""RViz's colour of an unknown cell (occupancy -1) in its ``map`` scheme."""


def map_rgba(log_odds: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 ROS/RViz map colours: grey from white (p = 0) to black (p = 1) in 101
    steps of occupancy percent, unknown cells RViz's grey-green (:data:`UNKNOWN_RGBA`)."""
    p = 1.0 / (1.0 + np.exp(-np.asarray(log_odds, dtype=np.float64)))
    percent = np.rint(100.0 * p)
    grey = np.rint(255.0 - 2.55 * percent).astype(np.uint8)
    rgba = np.empty((*grey.shape, 4), np.uint8)
    rgba[..., 0] = rgba[..., 1] = rgba[..., 2] = grey
    rgba[..., 3] = 255
    rgba[~np.asarray(observed, dtype=bool)] = UNKNOWN_RGBA
    return rgba


def _grid_frame(
    grid: Grid, geometry: GridGeometry, ns: int, width: int, first_ij: tuple[int, int] = (0, 0)
) -> None:
    """Frame, time, pose and cell size of a grid whose cell [0, 0] is map cell ``first_ij``."""
    res = float(geometry.resolution_m)
    grid.frame_id = FRAME_ID
    grid.column_count = width
    set_timestamp(grid.timestamp, ns)
    x0, y0 = geometry.uv_to_world(first_ij[1], first_ij[0])  # the cell's corner
    grid.pose.position.x = float(x0)
    grid.pose.position.y = float(y0)
    grid.pose.position.z = 0.0
    grid.pose.orientation.w = 1.0
    grid.cell_size.x = grid.cell_size.y = res


def encode_grid(step: StepRecord, geometry: GridGeometry, ns: int) -> Grid:
    """The map of a step as a foxglove.Grid: per cell the log-odds, the observed byte, then the
    display colour (red, green, blue, alpha; Foxglove picks these fields to colour the grid)."""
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
    cell = np.empty((height, width), dtype=[("v", value_dtype), ("o", "u1"), ("c", "u1", (4,))])
    cell["v"] = log_odds
    cell["o"] = observed.astype(bool)
    cell["c"] = map_rgba(log_odds, observed)
    grid = Grid()
    _grid_frame(grid, geometry, ns, width)
    grid.cell_stride = cell.dtype.itemsize
    grid.row_stride = cell.dtype.itemsize * width
    grid.fields.add(name=MAP_FIELDS[0], offset=0, type=_GRID_TYPES[value_dtype])
    offset = value_dtype.itemsize
    for name in MAP_FIELDS[1:]:
        grid.fields.add(name=name, offset=offset, type=PackedElementField.UINT8)
        offset += 1
    grid.data = cell.tobytes()
    return grid


def display_grid(
    fields: Mapping[str, np.ndarray],
    rgba: np.ndarray,
    geometry: GridGeometry,
    ns: int,
    first_ij: tuple[int, int] = (0, 0),
) -> Grid:
    """A display-only foxglove.Grid of uint8 value fields, then red, green, blue, alpha (cells
    with alpha 0 are not drawn); its cell [0, 0] is map cell ``first_ij``."""
    height, width = rgba.shape[:2]
    names = [*fields, "red", "green", "blue", "alpha"]
    cells = np.empty((height, width, len(names)), np.uint8)
    for k, values in enumerate(fields.values()):
        cells[..., k] = values
    cells[..., len(fields) :] = rgba
    grid = Grid()
    _grid_frame(grid, geometry, ns, width, first_ij)
    grid.cell_stride = len(names)
    grid.row_stride = len(names) * width
    for k, name in enumerate(names):
        grid.fields.add(name=name, offset=k, type=PackedElementField.UINT8)
    grid.data = cells.tobytes()
    return grid


def decode_grid(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """(log_odds (H, W) float32|float64, observed (H, W) bool) of a /map message (the colour
    fields, absent from logs of schema 1.0, are display only and not read)."""
    fields = {f.name: f for f in grid.fields}
    types = {v: k for k, v in _GRID_TYPES.items()}
    if not set(MAP_VALUE_FIELDS) <= set(fields) or fields["log_odds"].type not in types:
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


def kept_cells(offsets_ij: np.ndarray, area: int, observed: np.ndarray) -> np.ndarray:
    """(F, A, A) bool: the patch cells the prediction map reads, i.e. inside the map and
    unknown (not observed) in the step's map, in the order the values are stored."""
    h, w = observed.shape
    offsets = np.asarray(offsets_ij, dtype=np.int64).reshape(-1, 2)
    kept = np.zeros((len(offsets), area, area), bool)
    unknown = ~np.asarray(observed, dtype=bool)
    for f, (i0, j0) in enumerate(offsets):
        r0, r1 = max(int(i0), 0), min(int(i0) + area, h)
        c0, c1 = max(int(j0), 0), min(int(j0) + area, w)
        if r0 < r1 and c0 < c1:
            kept[f, r0 - i0 : r1 - i0, c0 - j0 : c1 - j0] = unknown[r0:r1, c0:c1]
    return kept


def _shuffle(values: np.ndarray) -> bytes:
    """Byte-shuffle float32 values: byte 0 of every value, then byte 1, ... (lossless)."""
    raw = np.ascontiguousarray(values, dtype="<f4").view(np.uint8).reshape(-1, 4)
    return raw.T.tobytes()


def _unshuffle(data: bytes, n: int) -> np.ndarray:
    if len(data) != 4 * n:
        raise InputError(f"corrupt prediction in log: {len(data)} bytes for {n} float32 values")
    planes = np.frombuffer(data, dtype=np.uint8).reshape(4, n)
    return np.ascontiguousarray(planes.T).view("<f4").reshape(n)


def encode_prediction(step: int, prediction: PredictionSet, observed: np.ndarray) -> Any:
    """The ``explog.Prediction`` of a step: per frontier its patch offset, and the mean and
    variance at the cells :func:`kept_cells` selects (the step's ``observed`` map)."""
    mean = np.asarray(prediction.mean)
    variance = np.asarray(prediction.variance)
    if mean.dtype != np.float32 or variance.dtype != np.float32 or mean.shape != variance.shape:
        raise ValueError(
            f"prediction mean/variance must be float32 of one shape, got {mean.dtype} "
            f"{mean.shape} and {variance.dtype} {variance.shape}"
        )
    area = int(mean.shape[-1]) if mean.ndim == 3 else 0
    kept = kept_cells(prediction.offsets_ij, area, observed)
    msg = schema.Prediction(step=int(step), area=area)
    array_to_proto(prediction.offsets_ij, msg.offsets_ij)
    msg.kept_mean = _shuffle(mean[kept])
    msg.kept_variance = _shuffle(variance[kept])
    return msg


def decode_prediction(msg: Any, observed: np.ndarray) -> PredictionSet:
    """The step's PredictionSet: stored cells bit for bit, the cells not stored NaN. Logs of
    schema 1.0 hold whole patches (``mean``/``variance`` arrays) and read back whole."""
    offsets = array_from_proto(msg.offsets_ij)
    if msg.HasField("mean"):
        return PredictionSet(
            offsets_ij=offsets,
            mean=array_from_proto(msg.mean),
            variance=array_from_proto(msg.variance),
        )
    area = int(msg.area)
    kept = kept_cells(offsets, area, observed)
    n = int(kept.sum())
    mean = np.full(kept.shape, np.nan, np.float32)
    variance = np.full(kept.shape, np.nan, np.float32)
    mean[kept] = _unshuffle(msg.kept_mean, n)
    variance[kept] = _unshuffle(msg.kept_variance, n)
    mean.flags.writeable = variance.flags.writeable = False
    return PredictionSet(offsets_ij=offsets, mean=mean, variance=variance)


def decode_step(
    msg: Any,
    log_odds: np.ndarray,
    observed: np.ndarray,
    prediction: PredictionSet | None,
    timings_s: StepTimings,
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
        timings_s=timings_s,
        scan_ranges_m=(
            array_from_proto(msg.scan_ranges_m) if msg.HasField("scan_ranges_m") else None
        ),
        previous_goal_end=GoalEnd(msg.previous_goal_end),
        relaxed_clearance=msg.relaxed_clearance,
    )


def encode_snapshot(snap: StateSnapshot) -> Any:
    """The ``explog.Snapshot`` message of a decision's state snapshot (without the run id)."""
    msg = schema.Snapshot(
        step=int(snap.step),
        ticks=int(snap.ticks),
        path_length_m=float(snap.path_length_m),
        yaw_rad=float(snap.yaw_rad),
        rng_states=snap.rng_states,
        dropout_seed=int(snap.dropout_seed),
        decisions_after_99=int(snap.decisions_after_99),
    )
    array_to_proto(np.asarray(snap.motion, np.float64).reshape(-1, 4), msg.motion)
    array_to_proto(np.asarray(snap.attempt_cells, np.int64), msg.attempt_cells)
    array_to_proto(np.asarray(snap.attempt_counts, np.int16), msg.attempt_counts)
    array_to_proto(np.asarray(snap.end_game_time_s, np.float64), msg.end_game_time_s)
    array_to_proto(np.asarray(snap.end_game_path_m, np.float64), msg.end_game_path_m)
    return msg


def decode_snapshot(msg: Any) -> StateSnapshot:
    return StateSnapshot(
        step=msg.step,
        ticks=msg.ticks,
        path_length_m=msg.path_length_m,
        yaw_rad=msg.yaw_rad,
        motion=array_from_proto(msg.motion),
        rng_states=msg.rng_states,
        dropout_seed=msg.dropout_seed,
        attempt_cells=array_from_proto(msg.attempt_cells),
        attempt_counts=array_from_proto(msg.attempt_counts),
        end_game_time_s=array_from_proto(msg.end_game_time_s),
        end_game_path_m=array_from_proto(msg.end_game_path_m),
        decisions_after_99=msg.decisions_after_99,
    )


def decode_scan(msg: Any) -> ScanRecord:
    return ScanRecord(
        sim_time_s=msg.sim_time_s,
        step=msg.step,
        pose=_pose_from_proto(msg.pose),
        coverage=msg.coverage,
        ranges_m=array_from_proto(msg.ranges_m) if msg.HasField("ranges_m") else None,
    )


def scan_ranges_bytes(ranges_m: np.ndarray) -> bytes:
    """``explog.Scan`` field 5 (``ranges_m``) as wire bytes, appended to
    :func:`recorder.wire.scan_bytes` (protobuf merges concatenated fields)."""
    array = schema.Array()
    array_to_proto(np.asarray(ranges_m, dtype=np.float64), array)
    body = array.SerializeToString(deterministic=True)
    return b"\x2a" + varint(len(body)) + body


WALL_TIME = "wall_time_s"
"""The one entry of the run's timing message (step -1): the rollout's wall time."""


def encode_timing(step: int, timings_s: StepTimings) -> Any:
    """A step's timing message: one entry per measured part (:meth:`StepTimings.items`)."""
    msg = schema.Timing(step=int(step))
    for name, seconds in timings_s.items():
        msg.entries.add(name=name, seconds=seconds)
    return msg


def decode_timing(msg: Any) -> StepTimings:
    try:
        return StepTimings.from_items({e.name: e.seconds for e in msg.entries})
    except KeyError as exc:
        raise InputError(f"step {msg.step} timing message: {exc.args[0]}") from None


def encode_wall_time(wall_time_s: float) -> Any:
    """The run's timing message (step -1), written with the status."""
    msg = schema.Timing(step=-1)
    msg.entries.add(name=WALL_TIME, seconds=float(wall_time_s))
    return msg


def decode_wall_time(msg: Any) -> float:
    """The wall time of a step -1 timing message (NaN if it has none)."""
    return next((e.seconds for e in msg.entries if e.name == WALL_TIME), math.nan)


_END_GAME_TIMES = (
    "time_to_90_s",
    "time_to_95_s",
    "time_to_99_s",
    "time_after_95_s",
    "time_after_99_s",
    "distance_after_95_m",
    "distance_after_99_m",
)


def encode_status(summary: RunSummary) -> Any:
    """The status message: the summary without its wall time (that goes to /explog/timing)."""
    e = summary.end_game
    times = {
        k: math.nan if getattr(e, k) is None else float(getattr(e, k)) for k in _END_GAME_TIMES
    }
    return schema.Status(
        status=summary.status,
        exploration_time_s=float(summary.exploration_time_s),
        coverage=float(summary.coverage),
        decision_steps=int(summary.decision_steps),
        path_length_m=float(summary.path_length_m),
        termination="" if summary.termination is None else str(summary.termination),
        termination_detail=summary.termination_detail,
        frontiers_left=int(summary.frontiers_left),
        frontier_cells_left=int(summary.frontier_cells_left),
        decisions_after_99=int(e.decisions_after_99),
        coverage_observable=(
            math.nan if summary.coverage_observable is None else float(summary.coverage_observable)
        ),
        **times,
    )


OBSERVABLE_SINCE = (2, 2)
"""The record schema from which status messages carry coverage_observable."""


def schema_since(version: str, since: tuple[int, int]) -> bool:
    """Whether record schema ``version`` ("major.minor") is ``since`` or later."""
    major, _, minor = version.partition(".")
    return major.isdigit() and minor.isdigit() and (int(major), int(minor)) >= since


def decode_status(msg: Any, wall_time_s: float, *, observable: bool = True) -> RunSummary:
    """The run summary of a status message; ``observable``: the message has the
    coverage_observable field (record schema 2.2 on; before, it reads None)."""
    observed = float(msg.coverage_observable) if observable else math.nan
    times = {k: getattr(msg, k) for k in _END_GAME_TIMES}
    try:
        status = RunStatus(msg.status)
    except ValueError:
        known = ", ".join(s.value for s in RunStatus)
        raise InputError(f"status record says {msg.status!r}, not one of {known}") from None
    return RunSummary(
        status=status,
        exploration_time_s=msg.exploration_time_s,
        coverage=msg.coverage,
        decision_steps=msg.decision_steps,
        path_length_m=msg.path_length_m,
        wall_time_s=wall_time_s,
        termination=Termination(msg.termination) if msg.termination else None,
        termination_detail=msg.termination_detail,
        frontiers_left=msg.frontiers_left,
        frontier_cells_left=msg.frontier_cells_left,
        end_game=EndGame(
            decisions_after_99=msg.decisions_after_99,
            **{k: None if math.isnan(v) else v for k, v in times.items()},
        ),
        coverage_observable=None if math.isnan(observed) else observed,
    )
