"""The Rerun sink: a ``.rrd`` recording for the Rerun viewer, with a blueprint in the file,
and optionally the same stream live to a viewer.

Uses its own ``rr.RecordingStream`` (never the global one). Application ``explog``; the
recording id is ``PLAN_METHOD_sSEED_RUNID8`` and the recording name ``PLAN METHOD seed SEED``
(from the run's configuration; a branch adds what it is to both, :func:`recording_identity`),
so two open recordings can be told apart and one run's recordings share an id. Timelines
``step`` (sequence) and ``sim_time`` (duration); no wall-clock timeline and no wall-clock
properties. Entities::

    world/map                  GridMap, uint8 RViz map colours (0-100 occupancy %, 255 unknown)
    world/prediction/mean      GridMap RGBA on the bounding box of the predicted cells: their
                               occupancy probability on a viridis ramp, transparent elsewhere
                               (the map's greys show the observed cells)
    world/prediction/variance  GridMap RGBA, the same cells' MC variance on a viridis ramp over
                               log10 variance from 1e-4 to 0.25 (display.VARIANCE_SCALE)
    world/prediction/areas     LineStrips3D, the outline of each frontier's predicted area
    world/plan                 LineStrips3D, the floor plan's outer polygon (static)
    world/robot                Transform3D (map -> robot) at every step (both timelines) and
                               every scan (sim_time only: on the step timeline the robot
                               stands where the step's beams start)
    world/robot/footprint      Cylinders3D of the robot's radius (static, in the robot frame)
    world/robot/heading        Arrows3D along the robot's x (static)
    world/robot/camera         Pinhole: the depth camera's frustum (field of view, max range)
    world/scan                 LineStrips3D, the beams of the scan at each decision step (world
                               frame); beams without a return end at the maximum range, greyed;
                               with sensor.log_all_scans also every scan's, on sim_time only
    world/trajectory/K         LineStrips3D, the driven path in segments of up to 100 poses
    world/path                 LineStrips3D, the planned path to the goal
    world/frontiers            Points3D, every frontier cell (small) and centroid (large)
    world/viewpoints           Arrows3D at the best yaw, coloured by the method's value
    world/goal                 Points3D, the chosen viewpoint
    coverage                   Scalars at every scan (fraction of free cells)
    metrics/UNIT               Scalars, one series per metric of that unit: value at the goal
    planner/goal               Scalars: information and utility of the goal (the method's unit)
    planner/path_cost          Scalars: path cost to the goal (m)
    planner/counts             Scalars: frontiers, viewpoints
    log                        TextLog of every decision and of the run's end

To keep the file small the map and the scene are logged at decision steps only; scans log only
the robot's transform and the coverage, in columns. A file recording batches rows into chunks
by size only, never by wall-clock ticks: the chunks, and hence the
file, are the same for the same records (``rerun rrd compare`` passes for two same-seed runs);
the rows wait in memory until 1 MB has gathered or the sink closes (the MCAP log is the
crash-safe archive).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Literal

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from explorer.mapping.grid import GridGeometry
from explorer.records import Pose2D, RunStart, RunStatus, RunSummary, ScanRecord, StepRecord
from explorer.registry import get as metric_spec
from recorder.codec import time_ns
from recorder.display import (
    OCCUPANCY_SCALE,
    PALETTE,
    VARIANCE_SCALE,
    display_metric,
    prediction_areas,
    prediction_layers,
    value_colors,
)

_GOAL_SERIES = ("information", "utility", "path_cost_m")
_BLUE = np.array([[40, 90, 220]], np.uint8)
_BEAM_HIT = np.array([255, 140, 0], np.uint8)
_BEAM_MISS = np.array([150, 150, 150], np.uint8)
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


def metric_unit(name: str) -> str:
    """Unit of a metric's values for plot names ("1" for an unregistered one)."""
    try:
        return metric_spec(name).unit
    except (KeyError, ValueError):
        return "1"


def _slug(unit: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in unit)


_UNKNOWN_RGBA = np.array([112, 137, 134, 255], np.uint8)


def _map_rgba(occupancy: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 map colours of an :func:`occupancy_u8` grid: white free to black
    occupied, unknown grey-green (as RViz's map colours)."""
    grey = np.rint(255.0 - 2.55 * np.minimum(occupancy, 100)).astype(np.uint8)
    out = np.dstack([grey, grey, grey, np.full_like(grey, 255)])
    out[occupancy == 255] = _UNKNOWN_RGBA
    return out


def _rgba_map(
    rgba: np.ndarray, cell_size_m: float, corner_xy_m: tuple[float, float], z: float
) -> rr.GridMap:
    """A GridMap of baked RGBA colours (row 0 at ``corner_xy_m``, rows along +y), drawn above
    the map; transparent cells show the map."""
    flipped = np.ascontiguousarray(rgba[::-1], dtype=np.uint8)
    height, width = flipped.shape[:2]
    return rr.GridMap(
        data=flipped.tobytes(),
        format=rr.components.ImageFormat(
            width=width, height=height, color_model="RGBA", channel_datatype="U8"
        ),
        cell_size=cell_size_m,
        translation=[corner_xy_m[0], corner_xy_m[1], z],
        draw_order=10.0,  # above the map (GridMaps at one height are ordered by this)
    )


def _u8(rgb: np.ndarray) -> np.ndarray:
    return np.asarray(np.clip(np.rint(255 * np.asarray(rgb)), 0, 255), dtype=np.uint8)


def plot_views(units: tuple[str, ...], method: str) -> list[tuple[str, str]]:
    """(title, entity) of every time-series plot: short titles (the series names in each
    plot's legend carry the units)."""
    return [
        ("Coverage", "/coverage"),
        *((f"Values [{u}]", f"/metrics/{_slug(u)}") for u in units),
        ("Goal", "/planner/goal"),
        ("Path cost", "/planner/path_cost"),
        ("Counts", "/planner/counts"),
    ]


LEGEND_W, LEGEND_H = 256, 14
"""A colour bar's size in legend pixels; its labels sit below it."""


@dataclass(frozen=True)
class Legend:
    """One colour scale's legend: its bar (H, W, 3) uint8 and labels at x positions under it."""

    entity: str
    title: str
    bar: np.ndarray
    ticks: tuple[tuple[float, str], ...]


def _bar_of(colors_at: np.ndarray) -> np.ndarray:
    """(LEGEND_H, LEGEND_W, 3): the colours ``colors_at`` (W, 3) repeated down."""
    return np.ascontiguousarray(np.repeat(colors_at[None, :, :3], LEGEND_H, axis=0))


def legends() -> tuple[Legend, ...]:
    """The legend of every colour scale in the recording: the map (RViz's colours of the
    occupancy percentage, unknown cells grey-green), the prediction's mean and variance
    (:data:`recorder.display.OCCUPANCY_SCALE`, :data:`recorder.display.VARIANCE_SCALE`), and
    the viewpoints' metric values (normalised to each decision's own range; the range's ends
    are logged with each step)."""
    from recorder.display import VARIANCE_FLOOR, VARIANCE_TOP, _ramp_u8, variance_scale

    t = np.linspace(0.0, 1.0, LEGEND_W)
    w = float(LEGEND_W - 1)
    occ = np.rint(100 * t[: LEGEND_W - 32] / t[LEGEND_W - 33]).astype(np.int64)
    map_bar = np.vstack([_map_rgba(occ[None, :])[0], np.repeat(_UNKNOWN_RGBA[None], 32, axis=0)])
    decades = [VARIANCE_FLOOR, 1e-3, 1e-2, 1e-1, VARIANCE_TOP]
    return (
        Legend(
            "legend/map",
            "Map: occupancy %",
            _bar_of(map_bar),
            ((0.0, "0 free"), (0.45 * w, "50"), (0.85 * w, "100 wall"), (w - 10, "unknown")),
        ),
        Legend(
            "legend/prediction",
            f"Prediction: {OCCUPANCY_SCALE}",
            _bar_of(_ramp_u8(t)),
            ((0.0, "0 free"), (0.5 * w, "0.5"), (w, "1 occupied")),
        ),
        Legend(
            "legend/variance",
            f"Variance (MC dropout): {VARIANCE_SCALE}",
            _bar_of(_ramp_u8(t)),
            tuple((float(variance_scale(np.array([v]))[0]) * w, f"{v:g}") for v in decades),
        ),
        Legend(
            "legend/values",
            "Viewpoint arrows: metric value, this decision's range",
            _bar_of(_ramp_u8(t)),
            ((0.0, "min"), (w, "max")),
        ),
    )


def _legend_view(name: str, origins: tuple[str, ...]) -> rrb.Spatial2DView:
    """A strip showing the colour bars of ``origins`` one above the other."""
    rows = len(origins)
    return rrb.Spatial2DView(
        name=name,
        origin="/legend",
        contents=[f"+ /{o}/**" for o in origins],
        visual_bounds=rrb.VisualBounds2D(
            x_range=[-24.0, LEGEND_W + 60.0], y_range=[-4.0, rows * _LEGEND_PITCH]
        ),
        background=[255, 255, 255],
    )


_LEGEND_PITCH = 44.0
"""Vertical distance between two stacked legends, in legend pixels."""


def blueprint(
    geometry: GridGeometry,
    units: tuple[str, ...] = (),
    method: str = "",
    *,
    active_tab: int | None = None,
) -> rrb.Blueprint:
    """The layout the viewer opens on: top-down Map / Prediction / Variance tabs on the left,
    each with the legend of its colours below it; coverage, the metric values at the goal (one
    plot per unit), the goal's information and path cost, frontier counts and the decision log
    on the right. The blueprint and selection panels start collapsed, so that every tab fits a
    1400 px window. ``active_tab`` (0-2) picks the tab the viewer opens on (the docs'
    screenshots)."""
    width_m, height_m = geometry.extent_m
    cx, cy = geometry.origin_x_m + width_m / 2, geometry.origin_y_m + height_m / 2
    eye = rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=(cx, cy, 1.3 * max(width_m, height_m)),
        look_target=(cx, cy, 0.0),
        eye_up=(0.0, 1.0, 0.0),
    )
    scene = ["+ /world/frontiers", "+ /world/robot/**", "+ /world/goal", "+ /world/plan"]
    plots = [rrb.TimeSeriesView(name=n, origin=o) for n, o in plot_views(units, method)]

    def tab(name: str, contents: list[str], legend: tuple[str, ...]) -> rrb.Vertical:
        return rrb.Vertical(
            rrb.Spatial3DView(name=name, origin="/world", contents=contents, eye_controls=eye),
            _legend_view(f"{name} legend", legend),
            row_shares=[7, 1.2 * len(legend)],
            name=name,
        )

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(
                tab(
                    "Map",
                    ["+ /world/**", "- /world/prediction/**"],
                    ("legend/map", "legend/values"),
                ),
                tab(
                    "Prediction",
                    [
                        "+ /world/map",
                        "+ /world/prediction/mean",
                        "+ /world/prediction/areas",
                        *scene,
                    ],
                    ("legend/prediction",),
                ),
                tab(
                    "Variance",
                    [
                        "+ /world/map",
                        "+ /world/prediction/variance",
                        "+ /world/prediction/areas",
                        *scene,
                    ],
                    ("legend/variance",),
                ),
                active_tab=active_tab,
            ),
            rrb.Vertical(
                rrb.Grid(*plots, grid_columns=2),
                rrb.TextLogView(name="Decisions", origin="/log"),
                row_shares=[3, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded"),
    )


LiveMode = Literal["spawn", "web"]


@dataclass(frozen=True)
class Live:
    """Stream the recording to a viewer while it is written: ``spawn`` a native viewer, or
    send it to the gRPC proxy of a ``web`` viewer already listening at ``host:grpc_port``
    (``explog.viewer.start_web_viewer`` starts one, bound where the user said)."""

    mode: LiveMode
    grpc_port: int = 9876
    host: str = "127.0.0.1"


def recording_identity(start: RunStart) -> tuple[str, str]:
    """(recording id, recording name) of a run: plan, method and seed; a branch (explog
    branch) says what it is in both; the id ends with the run id's first 4 bytes (the
    configuration's hash, recorder.provenance.run_id), so that runs with other settings, or a
    branch beside a run of the same settings, do not merge in a viewer where they are opened
    together, while the recordings of one run (its .rrd, a replay, the live stream) share it."""
    from recorder.provenance import run_id

    plan, method, seed = start.plan_name, start.method, start.seed
    rid, name = f"{plan}_{method}_s{seed}", f"{plan} {method} seed {seed}"
    p = start.provenance
    if "branch.at_step" in p:
        k, parent = p["branch.at_step"], p.get("branch.parent_method", "?")
        try:
            metric = str(json.loads(p.get("branch.config", "{}")).get("method", method))
        except ValueError:
            metric = method
        if p.get("branch.replicate"):
            r = p["branch.replicate"]
            rid += f"_k{k}_rep{r}"
            name += f" (reseeded at decision {k}, replicate {r})"
        elif p.get("branch.mode") == "swap":
            rid += f"_k{k}_swap_{metric}"
            name += f" (decision {k} by {metric})"
        else:
            rid += f"_from_{parent}_k{k}"
            name += f" ({parent} until decision {k})"
    return f"{rid}_{run_id(start).hex()[:8]}", name


def _file_batcher() -> rr.ChunkBatcherConfig:
    # Size-only batching plus a flush at every step: chunk boundaries follow the data, not
    # the wall clock, so the same records give the same file.
    return rr.ChunkBatcherConfig(
        flush_tick=timedelta(days=1), flush_num_bytes=1 << 20, flush_num_rows=1 << 40
    )


def _beam_strips(
    pose: Pose2D, ranges_m: np.ndarray, start: RunStart
) -> tuple[np.ndarray, np.ndarray]:
    """(B, 2, 3) beam segments from the pose in the world frame, and (B, 4) uint8 colours:
    blue to a return, grey to the maximum range where there was none."""
    ranges = np.asarray(ranges_m, dtype=np.float64)
    n = len(ranges)
    k = np.arange(n, dtype=np.float64)
    fov = start.fov_rad
    angles = pose.yaw_rad - fov / 2 + (k + 0.5) * (fov / n)
    hit = np.isfinite(ranges)
    reach = np.where(hit, ranges, start.max_range_m)
    z = np.full(n, 0.02)
    origin = np.column_stack([np.full(n, pose.x_m), np.full(n, pose.y_m), z])
    end = np.column_stack([pose.x_m + reach * np.cos(angles), pose.y_m + reach * np.sin(angles), z])
    colors = np.where(hit[:, None], _BEAM_HIT, _BEAM_MISS).astype(np.uint8)
    return np.stack([origin, end], axis=1), colors


class RrdSink:
    """Writes records to a Rerun recording saved at ``path`` (the caller renames it), and to a
    viewer too if ``live`` is given. The stream opens at :meth:`start` (its id comes from the
    run's configuration); ``recording_name`` overrides the derived name."""

    def __init__(
        self, path: Path | None, *, recording_name: str | None = None, live: Live | None = None
    ) -> None:
        if path is None and live is None:
            raise ValueError("RrdSink needs a file path, a live viewer, or both")
        self._path = path
        self._name = recording_name
        self._live = live
        self._rec: rr.RecordingStream | None = None
        self._start: RunStart | None = None
        self._metric_units: dict[str, list[str]] = {}
        self._last_xy: tuple[float, float] | None = None
        self._segments = 0
        self._beams_shown = False  # a decision's beams are on screen (sim_time)
        self._pending: list[tuple[int, int, float, float, float, float, bool]] = []
        # Beams of the buffered scans (sensor.log_all_scans): log time, segments, colours.
        self._pending_beams: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._closed = False
        self.url: str | None = None
        """The gRPC proxy the live stream goes to (with ``live``)."""

    def _open(self, start: RunStart, blueprint_: rrb.Blueprint) -> rr.RecordingStream:
        recording_id, name = recording_identity(start)
        rec = rr.RecordingStream(
            "explog",
            recording_id=recording_id,
            send_properties=False,  # the default properties hold the wall-clock start time
            batcher_config=_file_batcher() if self._live is None else None,
        )
        # Only the simulation's timelines: no wall-clock log_time, no log_tick.
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        sinks: list[object] = []
        if self._path is not None:
            sinks.append(rr.FileSink(str(self._path)))
        live = self._live
        if live is not None and live.mode == "spawn":
            rr.spawn(port=live.grpc_port, connect=False, hide_welcome_screen=True)
        if live is not None:
            host = f"[{live.host}]" if ":" in live.host else live.host
            self.url = f"rerun+http://{host}:{live.grpc_port}/proxy"
            sinks.append(rr.GrpcSink(self.url))
        rec.set_sinks(*sinks, default_blueprint=blueprint_)  # type: ignore[arg-type]
        rec.send_recording_name(self._name or name)
        return rec

    @property
    def _stream(self) -> rr.RecordingStream:
        assert self._rec is not None, "RrdSink.start() opens the stream"
        return self._rec

    def _time(self, step: int, sim_time_s: float) -> None:
        self._stream.set_time("step", sequence=int(step))
        self._stream.set_time("sim_time", duration=np.timedelta64(time_ns(sim_time_s), "ns"))

    def start(self, start: RunStart) -> None:
        self._start = start
        for name in start.metrics:
            self._metric_units.setdefault(start.units[name], []).append(name)
        layout = blueprint(start.geometry, tuple(self._metric_units), start.method)
        rec = self._rec = self._open(start, layout)
        rec.send_blueprint(layout)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        orange = [[255, 140, 0]]
        r = start.robot_radius_m
        rec.log(
            "world/robot/footprint",
            rr.Cylinders3D(lengths=[0.1], radii=[r], centers=[[0.0, 0.0, 0.05]], colors=orange),
            static=True,
        )
        rec.log(
            "world/robot/heading",
            rr.Arrows3D(origins=[[0.0, 0.0, 0.11]], vectors=[[2 * r, 0.0, 0.0]], colors=orange),
            static=True,
        )
        # A one-row camera: the frustum spans the field of view out to the maximum range.
        width, height = 90.0, 9.0
        focal = (width / 2) / math.tan(start.fov_rad / 2)
        rec.log(
            "world/robot/camera",
            rr.Pinhole(
                focal_length=focal,
                width=width,
                height=height,
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=1.0,  # the beams show the range; this the angle
                color=[255, 140, 0, 160],
            ),
            static=True,
        )
        # The camera looks along the robot's x: its (right, down, forward) axes are the
        # robot's (-y, -z, x).
        rec.log(
            "world/robot/camera",
            rr.Transform3D(
                translation=[0.0, 0.0, 0.12], mat3x3=[[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
            ),
            static=True,
        )
        # Constant styles are static: colours given per call cost more than the data.
        rec.log("world/path", rr.LineStrips3D.from_fields(colors=_GREEN, radii=[0.03]), static=True)
        rec.log("world/goal", rr.Points3D.from_fields(colors=_RED, radii=[0.15]), static=True)
        rec.log("world/scan", rr.LineStrips3D.from_fields(radii=[0.008]), static=True)
        rec.log("coverage", rr.SeriesLines(names="coverage (fraction of free cells)"), static=True)
        # One entity per plot, one series per scalar: a Rerun log call costs tens of us.
        for unit, names in self._metric_units.items():
            series = [f"{n} ({unit})" for n in names]
            rec.log(f"metrics/{_slug(unit)}", rr.SeriesLines(names=series), static=True)
        unit = start.units[start.method]
        goal_names = [f"information ({unit})", f"utility ({unit})"]
        rec.log("planner/goal", rr.SeriesLines(names=goal_names), static=True)
        rec.log("planner/path_cost", rr.SeriesLines(names="path cost (m)"), static=True)
        rec.log("planner/counts", rr.SeriesLines(names=["frontiers", "viewpoints"]), static=True)
        self._log_legends(rec)
        try:
            verts = np.asarray(json.loads(start.plan_json)["verts"], dtype=np.float64)
            loop = np.vstack([verts, verts[:1]])
            strip = np.column_stack([loop, np.full(len(loop), 0.03)])
            rec.log("world/plan", rr.LineStrips3D([strip], colors=[[90, 90, 90]]), static=True)
        except (ValueError, KeyError, TypeError, IndexError):
            pass  # a plan without a readable outer polygon is simply not drawn

    def _log_legends(self, rec: rr.RecordingStream) -> None:
        """Every colour bar, static; the metric values' range labels follow each step."""
        for legend in legends():
            top = _LEGEND_PITCH if legend.entity == "legend/values" else 0.0
            rec.log(legend.entity, rr.Transform3D(translation=[0.0, top, 0.0]), static=True)
            rec.log(f"{legend.entity}/bar", rr.Image(legend.bar), static=True)
            self._legend_labels(rec, legend, legend.ticks, static=True)

    @staticmethod
    def _legend_labels(
        rec: rr.RecordingStream,
        legend: Legend,
        ticks: tuple[tuple[float, str], ...],
        *,
        static: bool = False,
    ) -> None:
        xy = [[0.0, -6.0]] + [[x, LEGEND_H + 8.0] for x, _ in ticks]
        rec.log(
            f"{legend.entity}/labels",
            rr.Points2D(
                xy,
                labels=[legend.title, *(text for _, text in ticks)],
                radii=[0.5],
                colors=[[0, 0, 0]],
                show_labels=True,
            ),
            static=static,
        )

    def _buffer_pose(
        self, step: int, sim_time_s: float, pose: Pose2D, coverage: float, *, decision: bool
    ) -> None:
        self._pending.append(
            (step, time_ns(sim_time_s), pose.x_m, pose.y_m, pose.yaw_rad, coverage, decision)
        )

    def _send_pending(self) -> None:
        """Robot and coverage of the buffered scans and steps, as columns: one call per entity
        for many rows (a Rerun log call costs tens of microseconds, a scan ~1 ms to simulate)."""
        self._send_beams()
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
        rec = self._rec
        assert rec is not None
        zeros = np.zeros(len(x))
        quaternion = np.column_stack([zeros, zeros, np.sin(yaw / 2), np.cos(yaw / 2)])
        translation = np.column_stack([x, y, zeros])
        # Every pose on sim_time; on the step timeline only the decisions' poses, so that there
        # the robot stands where the step's beams (logged at the decision) start, instead of
        # at the last scan of the step's drive.
        rec.send_columns(
            "world/robot",
            [indexes[1]],
            rr.Transform3D.columns(translation=translation, quaternion=quaternion),
        )
        at = rows[:, 6] > 0
        if at.any():
            rec.send_columns(
                "world/robot",
                [
                    rr.TimeColumn("step", sequence=rows[at, 0].astype(np.int64)),
                    rr.TimeColumn("sim_time", duration=ns[at].astype("timedelta64[ns]")),
                ],
                rr.Transform3D.columns(translation=translation[at], quaternion=quaternion[at]),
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

    def _send_beams(self) -> None:
        """Every buffered scan's beams (sensor.log_all_scans) on ``sim_time`` only, at the
        scan's time, so that they start at the robot's pose of that scan; the step timeline
        keeps the decision steps' beams."""
        if not self._pending_beams:
            return
        beams, self._pending_beams = self._pending_beams, []
        ns = np.array([b[0] for b in beams], dtype=np.int64)
        self._stream.send_columns(
            "world/scan",
            [rr.TimeColumn("sim_time", duration=ns.astype("timedelta64[ns]"))],
            rr.LineStrips3D.columns(
                strips=np.concatenate([b[1] for b in beams]),
                colors=np.concatenate([b[2] for b in beams]),
            ).partition([len(b[1]) for b in beams]),
        )

    def scan(self, scan: ScanRecord) -> None:
        self._buffer_pose(scan.step, scan.sim_time_s, scan.pose, scan.coverage, decision=False)
        if scan.ranges_m is None and self._beams_shown:
            # The decision's beams start at the decision's pose: once the robot has moved on
            # (its next scan), they go, on sim_time (the step timeline keeps them).
            self._beams_shown = False
            rec = self._stream
            rec.reset_time()
            rec.set_time("sim_time", duration=np.timedelta64(time_ns(scan.sim_time_s), "ns"))
            rec.log("world/scan", rr.Clear(recursive=False))
        if scan.ranges_m is not None:  # sensor.log_all_scans
            assert self._start is not None
            strips, colors = _beam_strips(scan.pose, scan.ranges_m, self._start)
            self._pending_beams.append((time_ns(scan.sim_time_s), strips, colors))

    def step(self, step: StepRecord) -> None:
        start = self._start
        assert start is not None and self._rec is not None, "RunStart comes first"
        geometry, rec = start.geometry, self._rec
        self._buffer_pose(step.step, step.sim_time_s, step.pose, step.coverage, decision=True)
        # Live: the viewer follows the robot step by step; a file batches more rows per call.
        if self._live is not None or len(self._pending) >= _SCAN_BATCH:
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
        if step.scan_ranges_m is not None:
            self._beams(step.pose, step.scan_ranges_m, start)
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
                *geometry.cell_centers_m(ij[:, 0], ij[:, 1]),
                np.concatenate([np.full(len(cells), 0.01), np.full(len(cent), 0.05)]),
            ]
        )
        radii = np.concatenate([np.full(len(cells), res / 2), np.full(len(cent), 2 * res)])
        colors = _u8(PALETTE[owner % len(PALETTE)])
        self._stream.log("world/frontiers", rr.Points3D(xyz, radii=radii, colors=colors))

    def _viewpoints(self, step: StepRecord, start: RunStart) -> None:
        vps, rec = step.viewpoints, self._stream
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
        finite = np.asarray(values, np.float64)[np.isfinite(values)]
        if metric is not None and finite.size:
            unit = start.units.get(metric, "1")
            values_legend = legends()[-1]
            self._legend_labels(
                rec,
                values_legend,
                (
                    (0.0, f"{finite.min():.3g} {unit}"),
                    (float(LEGEND_W - 1), f"{finite.max():.3g} {unit} ({metric})"),
                ),
            )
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
        for unit, names in self._metric_units.items():
            at_goal = [
                float(vps.values[m][k]) if m in vps.values and 0 <= k < vps.count else math.nan
                for m in names
            ]
            rec.log(f"metrics/{_slug(unit)}", rr.Scalars(at_goal))
        rec.log("planner/goal", rr.Scalars([goal.information, goal.utility]))
        rec.log("planner/path_cost", rr.Scalars([goal.path_cost_m]))

    def _beams(self, pose: Pose2D, ranges_m: np.ndarray, start: RunStart) -> None:
        """The scan's beams as segments from the robot, blue to a return, grey to the maximum
        range where there was none."""
        assert self._rec is not None
        strips, colors = _beam_strips(pose, ranges_m, start)
        self._stream.log("world/scan", rr.LineStrips3D(strips, colors=colors))
        self._beams_shown = True

    def _prediction(self, step: StepRecord, geometry: GridGeometry) -> None:
        """The prediction (docs/method.md section 6) where it differs from the map: predicted
        occupancy and MC variance (on :data:`recorder.display.VARIANCE_SCALE`) as colour
        images over the bounding box of the predicted cells, transparent elsewhere, and the
        outline of each frontier's predicted area. The exact values are in the MCAP log."""
        layers = prediction_layers(step, geometry.shape)
        res = geometry.resolution_m
        i0, j0 = layers.first_ij
        h, w = layers.shown.shape
        corner = (geometry.origin_x_m + j0 * res, geometry.origin_y_m + i0 * res)
        # Rerun's GridMap draws a transparent cell black: the cells of the box that are not
        # predicted get the map's own colours instead (greys; RViz's unknown grey-green).
        box = (slice(i0, i0 + h), slice(j0, j0 + w))
        backdrop = _map_rgba(occupancy_u8(step.log_odds[box], step.observed[box]))
        shown = layers.shown[:, :, None]
        for name, rgba in (("mean", layers.mean_rgba), ("variance", layers.variance_rgba)):
            opaque = np.where(shown, rgba, backdrop)
            self._stream.log(f"world/prediction/{name}", _rgba_map(opaque, res, corner, 0.005))
        loops = prediction_areas(step, geometry.shape)
        strips = [
            np.column_stack(
                [
                    geometry.origin_x_m + loop[:, 1] * res,
                    geometry.origin_y_m + loop[:, 0] * res,
                    np.full(len(loop), 0.03),
                ]
            )
            for loop in loops
        ]
        colors = _u8(PALETTE[np.arange(len(loops)) % len(PALETTE)])
        self._stream.log(
            "world/prediction/areas",
            rr.LineStrips3D(strips, colors=colors, radii=[0.5 * res]),
        )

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
        if self._rec is None:
            return
        self._send_pending()
        level = (
            rr.TextLogLevel.INFO if summary.status is RunStatus.FINISHED else rr.TextLogLevel.WARN
        )
        # No wall time here: it would make two same-seed recordings differ (the MCAP keeps it).
        text = (
            f"run {summary.status}: exploration time {summary.exploration_time_s:.1f} s "
            f"(simulated), coverage {100 * summary.coverage:.1f}%, "
            f"{summary.decision_steps} steps, path {summary.path_length_m:.1f} m"
        )
        self._rec.log("log", rr.TextLog(text, level=level))

    def close(self) -> None:
        """Flush everything and write the footer. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._rec is None:
            if self._path is not None:
                self._path.touch()  # a run that never started: an empty file, removed after
            return
        self._send_pending()
        self._rec.flush()
        # Ends the file (footer) and any live stream; a served web stream stops here (the
        # caller may serve the finished file instead: explog run --live --web does).
        self._rec.disconnect()
