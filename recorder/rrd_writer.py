"""The Rerun sink: a ``.rrd`` recording for the Rerun viewer, with a blueprint in the file.

Uses its own ``rr.RecordingStream`` (never the global one) saved to a file. Timelines ``step``
(sequence) and ``sim_time`` (duration). Entities::

    world/map                  GridMap, uint8 RViz map colours (0-100 occupancy %, 255 unknown)
    world/prediction/mean      GridMap, RGBA, predicted occupancy inside the frontiers' areas
    world/prediction/variance  GridMap, RGBA, MC-dropout variance there
    world/plan                 LineStrips3D, the floor plan's outer polygon (static)
    world/robot, .../heading   Points3D + Arrows3D, at every scan and step
    world/trajectory/K         LineStrips3D, the driven path in segments of up to 100 poses
    world/path                 LineStrips3D, the planned path to the goal
    world/frontiers            Points3D, every frontier cell (small) and centroid (large)
    world/viewpoints           Arrows3D at the best yaw, coloured by the method's value
    world/goal                 Points3D, the chosen viewpoint
    coverage                   Scalars at every scan
    metrics                    Scalars, one series per metric: its value at the chosen viewpoint
    planner/goal               Scalars: information, utility, path_cost_m of the goal
    planner/counts             Scalars: frontiers, viewpoints
    log                        TextLog of every decision and of the run's end

To keep the file small the map and the scene are logged at decision steps only; scans log only
the robot and the coverage.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Literal

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from explorer.mapping.grid import GridGeometry
from explorer.records import Pose2D, RunStart, RunStatus, RunSummary, ScanRecord, StepRecord
from recorder.codec import time_ns
from recorder.display import PALETTE, display_metric, prediction_display, value_colors

_GOAL_SERIES = ("information", "utility", "path_cost_m")
_BLUE = np.array([[40, 90, 220]], np.uint8)
_GREEN = np.array([[30, 170, 60]], np.uint8)
_RED = np.array([[230, 20, 20]], np.uint8)
_TRAJECTORY_RADIUS = np.array([0.02], np.float32)
_SCAN_BATCH = 100
"""Robot poses and coverage are sent as columns once this many are buffered (or at the end)."""


def occupancy_u8(log_odds: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """(H, W) uint8 in the ROS/RViz map convention: 0-100 = occupancy %, 255 = unknown."""
    p = 1.0 / (1.0 + np.exp(-np.asarray(log_odds, dtype=np.float64)))
    out = np.rint(100.0 * p).astype(np.uint8)
    out[~np.asarray(observed, dtype=bool)] = 255
    return out


def _grid_map(image: np.ndarray, geometry: GridGeometry, z: float, **kwargs: object) -> rr.GridMap:
    # GridMap puts image row 0 at the top (largest y); the map's row 0 is at the bottom.
    flipped = np.ascontiguousarray(image[::-1])
    height, width = flipped.shape[:2]
    color_model: Literal["L", "RGBA"] = "L" if flipped.ndim == 2 else "RGBA"
    return rr.GridMap(
        data=flipped.tobytes(),
        format=rr.components.ImageFormat(
            width=width, height=height, color_model=color_model, channel_datatype="U8"
        ),
        cell_size=geometry.resolution_m,
        translation=[geometry.origin_x_m, geometry.origin_y_m, z],
        **kwargs,  # type: ignore[arg-type]
    )


def _u8(rgb: np.ndarray) -> np.ndarray:
    return np.asarray(np.clip(np.rint(255 * np.asarray(rgb)), 0, 255), dtype=np.uint8)


def blueprint(geometry: GridGeometry) -> rrb.Blueprint:
    """The layout the viewer opens on: top-down map tabs on the left, plots and log on the right."""
    width_m = geometry.width * geometry.resolution_m
    height_m = geometry.height * geometry.resolution_m
    cx, cy = geometry.origin_x_m + width_m / 2, geometry.origin_y_m + height_m / 2
    eye = rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=(cx, cy, 1.3 * max(width_m, height_m)),
        look_target=(cx, cy, 0.0),
        eye_up=(0.0, 1.0, 0.0),
    )
    scene = ["+ /world/frontiers", "+ /world/robot/**", "+ /world/goal", "+ /world/plan"]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(
                rrb.Spatial3DView(
                    name="Map",
                    origin="/world",
                    contents=["+ /world/**", "- /world/prediction/**"],
                    eye_controls=eye,
                ),
                rrb.Spatial3DView(
                    name="Prediction",
                    origin="/world",
                    contents=["+ /world/map", "+ /world/prediction/mean", *scene],
                    eye_controls=eye,
                ),
                rrb.Spatial3DView(
                    name="Variance",
                    origin="/world",
                    contents=["+ /world/map", "+ /world/prediction/variance", *scene],
                    eye_controls=eye,
                ),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="Coverage", origin="/coverage"),
                rrb.TimeSeriesView(name="Metric values at the goal", origin="/metrics"),
                rrb.TimeSeriesView(name="Goal", origin="/planner/goal"),
                rrb.TimeSeriesView(name="Frontiers and viewpoints", origin="/planner/counts"),
                rrb.TextLogView(name="Decisions", origin="/log"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


class RrdSink:
    """Writes records to a Rerun recording saved at ``path`` (the caller renames it)."""

    def __init__(self, path: Path, *, recording_name: str = "run") -> None:
        self._rec = rr.RecordingStream("explog")
        # Only the simulation's timelines: no wall-clock log_time, no log_tick.
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)
        self._rec.save(path)
        self._rec.send_recording_name(recording_name)
        self._start: RunStart | None = None
        self._last_xy: tuple[float, float] | None = None
        self._segments = 0
        self._pending: list[tuple[int, int, float, float, float, float]] = []
        self._closed = False

    def _time(self, step: int, sim_time_s: float) -> None:
        self._rec.set_time("step", sequence=int(step))
        self._rec.set_time("sim_time", duration=np.timedelta64(time_ns(sim_time_s), "ns"))

    def start(self, start: RunStart) -> None:
        self._start = start
        rec = self._rec
        rec.send_blueprint(blueprint(start.geometry))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        orange = [[255, 140, 0]]
        robot_style = rr.Points3D.from_fields(radii=[start.robot_radius_m], colors=orange)
        rec.log("world/robot", robot_style, static=True)
        # Constant styles are static: colours given per call cost more than the data.
        rec.log("world/path", rr.LineStrips3D.from_fields(colors=_GREEN, radii=[0.03]), static=True)
        rec.log("world/goal", rr.Points3D.from_fields(colors=_RED, radii=[0.15]), static=True)
        rec.log("world/robot/heading", rr.Arrows3D.from_fields(colors=orange), static=True)
        rec.log("coverage", rr.SeriesLines(names="coverage"), static=True)
        # One entity per plot, one series per scalar: a Rerun log call costs tens of us.
        rec.log("metrics", rr.SeriesLines(names=list(start.metrics)), static=True)
        rec.log("planner/goal", rr.SeriesLines(names=list(_GOAL_SERIES)), static=True)
        rec.log("planner/counts", rr.SeriesLines(names=["frontiers", "viewpoints"]), static=True)
        try:
            verts = np.asarray(json.loads(start.plan_json)["verts"], dtype=np.float64)
            loop = np.vstack([verts, verts[:1]])
            strip = np.column_stack([loop, np.full(len(loop), 0.03)])
            rec.log("world/plan", rr.LineStrips3D([strip], colors=[[90, 90, 90]]), static=True)
        except (ValueError, KeyError, TypeError, IndexError):
            pass  # a plan without a readable outer polygon is simply not drawn

    def _buffer_pose(self, step: int, sim_time_s: float, pose: Pose2D, coverage: float) -> None:
        self._pending.append(
            (step, time_ns(sim_time_s), pose.x_m, pose.y_m, pose.yaw_rad, coverage)
        )

    def _send_pending(self) -> None:
        """Robot and coverage of the buffered scans and steps, as columns: one call per entity
        for many rows (a Rerun log call costs tens of microseconds, a scan ~1 ms to simulate)."""
        if not self._pending:
            return
        rows = np.asarray(self._pending, dtype=np.float64)
        self._pending.clear()
        ns = rows[:, 1].astype(np.int64)  # integers below 2**53: exact in float64
        indexes = [
            rr.TimeColumn("step", sequence=rows[:, 0].astype(np.int64)),
            rr.TimeColumn("sim_time", duration=ns.astype("timedelta64[ns]")),
        ]
        x, y, yaw = rows[:, 2], rows[:, 3], rows[:, 4]
        robot = np.column_stack([x, y, np.full(len(x), 0.06)])
        heading = np.column_stack([0.4 * np.cos(yaw), 0.4 * np.sin(yaw), np.zeros(len(x))])
        rec = self._rec
        rec.send_columns("world/robot", indexes, rr.Points3D.columns(positions=robot))
        rec.send_columns(
            "world/robot/heading",
            indexes,
            rr.Arrows3D.columns(origins=robot + [0.0, 0.0, 0.01], vectors=heading),
        )
        rec.send_columns("coverage", indexes, rr.Scalars.columns(scalars=rows[:, 5]))
        # The driven path grows by one segment entity per batch (all stay visible), so the file
        # holds each position once instead of the whole path again at every step; a segment
        # shows from the time of its last pose on.
        segment = np.column_stack([x, y, np.full(len(x), 0.04)])
        if self._last_xy is not None:
            segment = np.vstack([[*self._last_xy, 0.04], segment])
        self._last_xy = (float(x[-1]), float(y[-1]))
        rec.set_time("step", sequence=int(rows[-1, 0]))
        rec.set_time("sim_time", duration=np.timedelta64(int(ns[-1]), "ns"))
        rec.log(
            f"world/trajectory/{self._segments}",
            rr.LineStrips3D([segment], colors=_BLUE, radii=_TRAJECTORY_RADIUS),
        )
        self._segments += 1

    def scan(self, scan: ScanRecord) -> None:
        self._buffer_pose(scan.step, scan.sim_time_s, scan.pose, scan.coverage)

    def step(self, step: StepRecord) -> None:
        start = self._start
        assert start is not None, "RunStart comes first"
        geometry, rec = start.geometry, self._rec
        self._buffer_pose(step.step, step.sim_time_s, step.pose, step.coverage)
        if len(self._pending) >= _SCAN_BATCH:
            self._send_pending()
        self._time(step.step, step.sim_time_s)
        occupancy = occupancy_u8(step.log_odds, step.observed)
        rec.log("world/map", _grid_map(occupancy, geometry, 0.0, colormap="RvizMap"))
        path = np.asarray(step.path_xy_m, dtype=np.float64).reshape(-1, 2)
        strip = np.column_stack([path, np.full(len(path), 0.05)])
        rec.log("world/path", rr.LineStrips3D([strip]))
        self._frontiers(step, geometry)
        self._viewpoints(step, start)
        if step.prediction is not None:
            self._prediction(step, geometry)
        rec.log("planner/counts", rr.Scalars([step.frontiers.count, step.viewpoints.count]))
        rec.log("log", rr.TextLog(self._decision_text(step), level=rr.TextLogLevel.INFO))

    def _frontiers(self, step: StepRecord, geometry: GridGeometry) -> None:
        """Cells (small) and centroids (large) of every frontier in one Points3D, one colour
        per frontier."""
        fs = step.frontiers
        sizes = np.diff(np.asarray(fs.offsets, dtype=np.int64)).astype(np.intp)
        owner = np.concatenate([np.repeat(np.arange(fs.count), sizes), np.arange(fs.count)])
        cells = np.asarray(fs.cells_ij, dtype=np.float64).reshape(-1, 2)
        cent = np.asarray(fs.centroids_ij, dtype=np.float64).reshape(-1, 2)
        ij = np.vstack([cells, cent])
        res = geometry.resolution_m
        xyz = np.column_stack(
            [
                geometry.origin_x_m + (ij[:, 1] + 0.5) * res,
                geometry.origin_y_m + (ij[:, 0] + 0.5) * res,
                np.concatenate([np.full(len(cells), 0.01), np.full(len(cent), 0.05)]),
            ]
        )
        radii = np.concatenate([np.full(len(cells), res / 2), np.full(len(cent), 2 * res)])
        colors = _u8(PALETTE[owner % len(PALETTE)])
        self._rec.log("world/frontiers", rr.Points3D(xyz, radii=radii, colors=colors))

    def _viewpoints(self, step: StepRecord, start: RunStart) -> None:
        vps, rec = step.viewpoints, self._rec
        metric = display_metric(vps.values, start.method)
        values = vps.values[metric] if metric is not None else np.zeros(vps.count)
        yaw_idx = vps.yaw_index.get(metric) if metric is not None else None
        yaw = (
            2 * np.pi * np.asarray(yaw_idx, dtype=np.float64) / start.n_yaws
            if yaw_idx is not None
            else np.zeros(vps.count)
        )
        xy = np.asarray(vps.xy_m, dtype=np.float64).reshape(-1, 2)
        origins = np.column_stack([xy, np.full(len(xy), 0.02)])
        vectors = np.column_stack([0.3 * np.cos(yaw), 0.3 * np.sin(yaw), np.zeros(len(yaw))])
        rec.log(
            "world/viewpoints",
            rr.Arrows3D(
                origins=origins,
                vectors=vectors,
                colors=_u8(value_colors(values)),
            ),
        )
        goal = step.goal
        if goal is None:
            rec.log("world/goal", rr.Clear(recursive=False))
            return
        rec.log(
            "world/goal",
            rr.Points3D(
                np.array([[goal.pose.x_m, goal.pose.y_m, 0.1]]),
                labels=[f"goal F{goal.frontier_index}"],
            ),
        )
        k = goal.viewpoint_index
        at_goal = [
            float(vps.values[m][k]) if m in vps.values and 0 <= k < vps.count else math.nan
            for m in start.metrics
        ]
        rec.log("metrics", rr.Scalars(at_goal))
        rec.log("planner/goal", rr.Scalars([goal.information, goal.utility, goal.path_cost_m]))

    def _prediction(self, step: StepRecord, geometry: GridGeometry) -> None:
        mean, var, shown = prediction_display(step, geometry.shape)
        alpha = np.where(shown, 200, 0).astype(np.uint8)
        grey = _u8(1.0 - np.clip(mean, 0.0, 1.0))  # free white, occupied black, as the map
        mean_rgba = np.dstack([grey, grey, grey, alpha])
        # Bernoulli variance is at most 0.25: scale so that 0.25 is the top of the ramp.
        ramp = _u8(value_colors(np.concatenate([[0.0, 0.25], np.clip(var.ravel(), 0, 0.25)]))[2:])
        var_rgba = np.dstack([ramp.reshape(*geometry.shape, 3), alpha])
        self._rec.log("world/prediction/mean", _grid_map(mean_rgba, geometry, 0.005))
        self._rec.log("world/prediction/variance", _grid_map(var_rgba, geometry, 0.005))

    def _decision_text(self, step: StepRecord) -> str:
        head = (
            f"step {step.step} t={step.sim_time_s:.1f} s coverage {100 * step.coverage:.1f}%: "
            f"{step.frontiers.count} frontiers, {step.viewpoints.count} viewpoints"
        )
        g = step.goal
        if g is None:
            return head + "; nothing left to explore"
        return (
            f"{head}; goal F{g.frontier_index} viewpoint {g.viewpoint_index} at "
            f"({g.pose.x_m:.2f}, {g.pose.y_m:.2f}) I={g.information:.4g} "
            f"cost={g.path_cost_m:.2f} m U={g.utility:.4g}"
        )

    def summary(self, summary: RunSummary) -> None:
        self._send_pending()
        level = (
            rr.TextLogLevel.INFO if summary.status is RunStatus.FINISHED else rr.TextLogLevel.WARN
        )
        text = (
            f"run {summary.status}: exploration time {summary.exploration_time_s:.1f} s, "
            f"coverage {100 * summary.coverage:.1f}%, {summary.decision_steps} steps, "
            f"path {summary.path_length_m:.1f} m, wall {summary.wall_time_s:.1f} s"
        )
        self._rec.log("log", rr.TextLog(text, level=level))

    def close(self) -> None:
        """Flush everything and write the footer. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._send_pending()
        self._rec.flush()
        self._rec.disconnect()
