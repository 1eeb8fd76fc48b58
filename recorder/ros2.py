"""ROS 2 bags: a run's log as a bag for ``ros2 bag play`` and RViz2, and maps out of bags.

A rosbag2 folder with ``metadata.yaml`` and one MCAP storage file of CDR-serialised messages
of the ROS 2 Jazzy definitions (``rosbags``, pure Python, no ROS installation needed, builds
and serialises them); the files are written and read, with their CRCs, by
:mod:`recorder.ros2_storage`. Times: header stamps and bag times are the MCAP log's
(2000-01-01T00:00:00Z + simulated time), and ``/clock`` carries the same, so ``ros2 bag play
--clock`` and ``use_sim_time`` agree. Frames as in the MCAP log: ``map``, ``base_link``,
``camera_link``.

=================  =================================  =========================================
topic              type                               when
=================  =================================  =========================================
/clock             rosgraph_msgs/msg/Clock            every scan and decision step
/tf                tf2_msgs/msg/TFMessage             map -> base_link, every scan and step
/tf_static         tf2_msgs/msg/TFMessage             base_link -> camera_link, once (latched)
/map               nav_msgs/msg/OccupancyGrid         every step (latched): -1 unknown, 0-100 %
/scan              sensor_msgs/msg/LaserScan          every step with beams (camera_link); every
                                                      scan where the log has every scan's ranges
/plan              nav_msgs/msg/Path                  every step
/goal              geometry_msgs/msg/PoseStamped      every step with a goal
/frontiers         visualization_msgs/msg/MarkerArray every step: cells (cube list), centroids
/viewpoints        visualization_msgs/msg/MarkerArray every step: an arrow per viewpoint, goal
=================  =================================  =========================================
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from explorer.errors import InputError
from explorer.records import Pose2D, ScanRecord, StepRecord

MSG = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/plan": "nav_msgs/msg/Path",
    "/goal": "geometry_msgs/msg/PoseStamped",
    "/frontiers": "visualization_msgs/msg/MarkerArray",
    "/viewpoints": "visualization_msgs/msg/MarkerArray",
}
"""Topic -> ROS 2 message type of an exported bag."""
_LATCHED = ("/map", "/tf_static")
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"


@functools.cache
def _typestore() -> Any:
    """The ROS 2 Jazzy typestore (built once: building it takes most of a second)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class BagSummary:
    path: Path
    messages: dict[str, int]  # topic -> count


class _Msgs:
    """Builders of the messages from the run's records (one typestore)."""

    def __init__(self, ts: Any) -> None:
        self.ts = ts
        self.T = ts.types

    def time(self, ns: int) -> Any:
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    def header(self, ns: int, frame: str) -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame)

    def pose(self, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        T = self.T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
            orientation=self.quat(yaw),
        )

    def quat(self, yaw: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
        )

    def tf(
        self, ns: int, parent: str, child: str, x: float, y: float, yaw: float, z: float = 0.0
    ) -> Any:
        T = self.T
        transform = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z)),
            rotation=self.quat(yaw),
        )
        stamped = T["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child, transform=transform
        )
        return T["tf2_msgs/msg/TFMessage"](transforms=[stamped])

    def clock(self, ns: int) -> Any:
        return self.T["rosgraph_msgs/msg/Clock"](clock=self.time(ns))

    def grid(self, step: StepRecord, geometry: Any, ns: int) -> Any:
        T = self.T
        p = 1.0 / (1.0 + np.exp(-np.asarray(step.log_odds, np.float64)))
        data = np.rint(100.0 * p).astype(np.int8)
        data[~np.asarray(step.observed, bool)] = -1
        h, w = data.shape
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=self.time(ns),
            resolution=float(geometry.resolution_m),
            width=w,
            height=h,
            origin=self.pose(geometry.origin_x_m, geometry.origin_y_m, 0.0),
        )
        return T["nav_msgs/msg/OccupancyGrid"](
            header=self.header(ns, "map"), info=info, data=data.ravel()
        )

    def scan(self, ranges_m: np.ndarray, fov_rad: float, max_range_m: float, ns: int) -> Any:
        ranges = np.asarray(ranges_m, dtype=np.float64)
        n = len(ranges)
        step = fov_rad / n
        return self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(ns, "camera_link"),
            angle_min=-fov_rad / 2 + step / 2,
            angle_max=fov_rad / 2 - step / 2,
            angle_increment=step,
            time_increment=0.0,
            scan_time=0.0,
            range_min=0.0,
            range_max=float(max_range_m),
            ranges=np.where(np.isfinite(ranges), ranges, np.inf).astype(np.float32),
            intensities=np.zeros(0, np.float32),
        )

    def stamped(self, ns: int, pose: Pose2D) -> Any:
        return self.T["geometry_msgs/msg/PoseStamped"](
            header=self.header(ns, "map"), pose=self.pose(pose.x_m, pose.y_m, pose.yaw_rad)
        )

    def path(self, xy: np.ndarray, ns: int) -> Any:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        d = np.diff(xy, axis=0)
        yaw = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
        yaw = np.concatenate([yaw, yaw[-1:]]) if len(yaw) else np.zeros(len(xy))
        poses = [
            self.T["geometry_msgs/msg/PoseStamped"](
                header=self.header(ns, "map"), pose=self.pose(x, y, a)
            )
            for (x, y), a in zip(xy, yaw, strict=True)
        ]
        return self.T["nav_msgs/msg/Path"](header=self.header(ns, "map"), poses=poses)

    def marker(self, ns: int, name: str, ident: int, kind: int, **fields: Any) -> Any:
        T = self.T
        M = T["visualization_msgs/msg/Marker"]
        defaults: dict[str, Any] = dict(
            header=self.header(ns, "map"),
            ns=name,
            id=ident,
            type=kind,
            action=M.ADD,
            pose=self.pose(0.0, 0.0, 0.0),
            scale=T["geometry_msgs/msg/Vector3"](x=1.0, y=1.0, z=1.0),
            color=self.color((1.0, 1.0, 1.0)),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](
                header=self.header(ns, "map"), format="", data=np.zeros(0, np.uint8)
            ),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
        )
        defaults.update(fields)
        return M(**defaults)

    def delete_all(self, ns: int) -> Any:
        M = self.T["visualization_msgs/msg/Marker"]
        return self.marker(ns, "", 0, M.CUBE, action=M.DELETEALL)

    def color(self, rgb: Any, alpha: float = 1.0) -> Any:
        r, g, b = (float(v) for v in rgb)
        return self.T["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=float(alpha))

    def point(self, x: float, y: float, z: float) -> Any:
        return self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def frontiers(self, step: StepRecord, geometry: Any, ns: int) -> Any:
        from recorder.display import PALETTE

        M = self.T["visualization_msgs/msg/Marker"]
        fs = step.frontiers
        cells = np.asarray(fs.cells_ij, dtype=np.float64).reshape(-1, 2)
        offsets = np.asarray(fs.offsets, dtype=np.int64)
        res = float(geometry.resolution_m)
        markers = [self.delete_all(ns)]
        cent = np.asarray(fs.centroids_ij, dtype=np.float64).reshape(-1, 2)
        for f in range(fs.count):
            mine = cells[offsets[f] : offsets[f + 1]]
            x, y = geometry.cell_centers_m(mine[:, 0], mine[:, 1])
            rgb = PALETTE[f % len(PALETTE)]
            markers.append(
                self.marker(
                    ns,
                    "frontier_cells",
                    f,
                    M.CUBE_LIST,
                    scale=self.T["geometry_msgs/msg/Vector3"](x=res, y=res, z=0.02),
                    color=self.color(rgb),
                    points=[self.point(a, b, 0.01) for a, b in zip(x, y, strict=True)],
                )
            )
            cx, cy = geometry.cell_centers_m(cent[f : f + 1, 0], cent[f : f + 1, 1])
            markers.append(
                self.marker(
                    ns,
                    "frontier_centroids",
                    f,
                    M.SPHERE,
                    pose=self.pose(float(cx[0]), float(cy[0]), 0.0, z=0.05),
                    scale=self.T["geometry_msgs/msg/Vector3"](x=0.2, y=0.2, z=0.2),
                    color=self.color(rgb),
                )
            )
        return self.T["visualization_msgs/msg/MarkerArray"](markers=markers)

    def viewpoints(self, step: StepRecord, method: str, n_yaws: int, ns: int) -> Any:
        from recorder.display import display_metric, value_colors

        M = self.T["visualization_msgs/msg/Marker"]
        vps = step.viewpoints
        metric = display_metric(vps.values, method)
        values = vps.values[metric] if metric is not None else np.zeros(vps.count)
        yaw_index = vps.yaw_index.get(metric) if metric is not None else None
        yaw = (
            np.zeros(vps.count)
            if yaw_index is None
            else 2 * np.pi * np.asarray(yaw_index, np.float64) / n_yaws
        )
        xy = np.asarray(vps.xy_m, dtype=np.float64).reshape(-1, 2)
        rgb = value_colors(values)
        markers = [self.delete_all(ns)]
        scale = self.T["geometry_msgs/msg/Vector3"](x=0.3, y=0.04, z=0.04)
        for k in range(vps.count):
            markers.append(
                self.marker(
                    ns,
                    f"viewpoints ({metric or 'none'})",
                    k,
                    M.ARROW,
                    pose=self.pose(xy[k, 0], xy[k, 1], float(yaw[k]), z=0.02),
                    scale=scale,
                    color=self.color(rgb[k]),
                )
            )
        if step.goal is not None:
            g = step.goal.pose
            markers.append(
                self.marker(
                    ns,
                    "goal",
                    0,
                    M.SPHERE,
                    pose=self.pose(g.x_m, g.y_m, g.yaw_rad, z=0.1),
                    scale=self.T["geometry_msgs/msg/Vector3"](x=0.3, y=0.3, z=0.3),
                    color=self.color((1.0, 0.0, 0.0)),
                )
            )
        return self.T["visualization_msgs/msg/MarkerArray"](markers=markers)


def export_ros2_bag(log_path: Path, out: Path, *, overwrite: bool = False) -> BagSummary:
    """Write the log at ``log_path`` as a ROS 2 bag folder ``out`` (see the module docstring).

    The bag is built in a hidden sibling of ``out`` and renamed into place when complete
    (:class:`recorder.outputs.StagedFolder`): a failure leaves nothing under ``out``, and
    ``overwrite`` replaces an existing bag only if it holds nothing but a bag's own files
    (:func:`bag_files`), only once the new one is complete.
    """
    from recorder.outputs import StagedFolder, check_out, check_replaceable
    from recorder.reader import read_log

    out = check_out(out, inputs=[log_path])
    check_replaceable(out, bag_files(out), overwrite=overwrite)  # refuse before any work
    log = read_log(log_path)
    stage = StagedFolder(out, owned=bag_files(out), overwrite=overwrite, inputs=[log_path])
    try:
        stage.path.mkdir()
        counts = _write_bag_files(stage.path, out.name, log)
        stage.commit()
    finally:
        stage.discard()
    return BagSummary(out, counts)


def bag_files(out: Path) -> frozenset[str]:
    """The files :func:`export_ros2_bag` writes into the bag folder ``out``: what
    ``--overwrite`` may replace there (anything else in it refuses the overwrite)."""
    return frozenset({"metadata.yaml", f"{Path(out).name}.mcap"})


def _write_bag_files(folder: Path, stem: str, log: Any) -> dict[str, int]:
    """Write the bag's ``STEM.mcap`` and ``metadata.yaml`` into ``folder`` (which exists);
    returns the message count of each topic."""
    from recorder import codec
    from recorder.ros2_storage import BagFileWriter

    start = log.start
    geometry = start.geometry
    ts = _typestore()
    m = _Msgs(ts)
    writer = BagFileWriter(folder, stem, {t: (k, t in _LATCHED) for t, k in MSG.items()}, ts)
    try:

        def put(topic: str, ns: int, msg: Any) -> None:
            writer.write(topic, ns, bytes(ts.serialize_cdr(msg, MSG[topic])))

        first_ns = codec.log_time_ns(log.start_time_s)
        put("/tf_static", first_ns, m.tf(first_ns, "base_link", "camera_link", 0, 0, 0, 0.02))
        scan_ns = -1  # the last scan's /scan (ranges of every scan, sensor.log_all_scans)
        for record in log.records():
            if isinstance(record, ScanRecord):
                ns = codec.log_time_ns(record.sim_time_s)
                p = record.pose
                put("/clock", ns, m.clock(ns))
                put("/tf", ns, m.tf(ns, "map", "base_link", p.x_m, p.y_m, p.yaw_rad))
                if record.ranges_m is not None:
                    scan = m.scan(record.ranges_m, start.fov_rad, start.max_range_m, ns)
                    put("/scan", ns, scan)
                    scan_ns = ns
                continue
            if not isinstance(record, StepRecord):
                continue  # the start and the summary have no ROS counterpart here
            step = record
            ns = codec.log_time_ns(step.sim_time_s)
            p = step.pose
            put("/clock", ns, m.clock(ns))
            put("/tf", ns, m.tf(ns, "map", "base_link", p.x_m, p.y_m, p.yaw_rad))
            put("/map", ns, m.grid(step, geometry, ns))
            if step.scan_ranges_m is not None and ns != scan_ns:  # not that scan again
                scan = m.scan(step.scan_ranges_m, start.fov_rad, start.max_range_m, ns)
                put("/scan", ns, scan)
            put("/plan", ns, m.path(step.path_xy_m, ns))
            if step.goal is not None:
                put("/goal", ns, m.stamped(ns, step.goal.pose))
            put("/frontiers", ns, m.frontiers(step, geometry, ns))
            put("/viewpoints", ns, m.viewpoints(step, start.method, start.n_yaws, ns))
    except BaseException:
        writer.abort()
        raise
    writer.close()
    return writer.counts


@dataclass(frozen=True, eq=False)
class BagGrid:
    """An OccupancyGrid taken from a bag."""

    data: np.ndarray  # (H, W) int8, row 0 at the origin (bottom): -1 unknown, 0-100 occupancy %
    resolution_m: float
    origin_m: tuple[float, float]
    time_s: float  # bag time of the message, seconds after the bag's first message
    frame_id: str
    unchecked: str = ""
    """"" when the bag's CRCs were checked; else why damage in it cannot be detected."""


def read_occupancy_grid(bag: Path, *, topic: str = "/map", at: str = "last") -> BagGrid:
    """The OccupancyGrid on ``topic`` of a ROS 2 bag: the last one, or (``at`` a number of
    seconds after the bag's start) the last one at or before that time.

    The whole bag is read and its CRCs checked where it has them (:mod:`recorder.ros2_storage`;
    :attr:`BagGrid.unchecked` says when it has none). Bad input (no such topic, not an
    OccupancyGrid, nothing before the time) and a damaged bag (any failure to read or
    deserialise, a message that is not a consistent grid) are an InputError line."""
    from recorder.ros2_storage import damaged, read_topic

    bag = Path(bag)
    when: float | None = None
    if at != "last":
        try:
            when = float(at)
        except ValueError:
            raise InputError(f"--at {at!r}: pass 'last' or seconds after the bag's start") from None
    found = read_topic(bag, topic, OCCUPANCY_GRID)
    if topic not in found.topics:
        names = ", ".join(sorted(found.topics)) or "none"
        raise InputError(f"{bag}: no topic {topic} (topics: {names}); pass --topic")
    if found.topics[topic] != OCCUPANCY_GRID:
        raise InputError(
            f"{bag}: {topic} is {found.topics[topic]}, not {OCCUPANCY_GRID}; pass --topic"
        )
    t0 = found.start_ns
    chosen: tuple[int, bytes] | None = None
    for t, raw in found.messages:  # the latest at or before the time (the last of equals)
        if when is not None and not (t - t0) / 1e9 <= when:
            continue
        if chosen is None or t >= chosen[0]:
            chosen = (t, raw)
    if chosen is None:
        raise InputError(f"{bag}: no {topic} message at or before {when} s; pass a later --at")
    time_s = (chosen[0] - t0) / 1e9
    try:
        grid = _grid_of(_typestore().deserialize_cdr(chosen[1], OCCUPANCY_GRID), time_s)
    except InputError as exc:
        raise damaged(bag, f"the {topic} message at {time_s:.3f} s {exc}") from None
    except Exception as exc:  # noqa: BLE001 - the CDR decoder raises many kinds of errors
        why = f"does not deserialise ({type(exc).__name__}: {exc})"
        raise damaged(bag, f"the {topic} message at {time_s:.3f} s {why}") from None
    return dataclasses.replace(grid, unchecked=found.unchecked)


def _grid_of(msg: Any, time_s: float) -> BagGrid:
    """The grid of a deserialised OccupancyGrid; InputError (a phrase) if it is not one."""
    info = msg.info
    q = info.origin.orientation
    if not abs(q.x) + abs(q.y) + abs(q.z) <= 1e-9:  # NaN too
        raise InputError("is rotated (only axis-aligned maps import) or not finite")
    h, w = int(info.height), int(info.width)
    data = np.asarray(msg.data, dtype=np.int8)
    if data.size != h * w or h == 0 or w == 0:
        raise InputError(f"holds {data.size} cells for {w} x {h}")
    if data.size and not ((data >= -1) & (data <= 100)).all():
        raise InputError("holds occupancy values outside -1 (unknown) and 0-100")
    return BagGrid(
        data=data.reshape(h, w),
        # float32 on the wire: the shortest decimal that reads back as that float32 (0.05, not
        # 0.05000000074505806)
        resolution_m=float(str(np.float32(info.resolution))),
        origin_m=(float(info.origin.position.x), float(info.origin.position.y)),
        time_s=time_s,
        frame_id=str(msg.header.frame_id),
    )


def is_bag(path: Path) -> bool:
    """A rosbag2 folder (``metadata.yaml`` inside)."""
    return Path(path).is_dir() and (Path(path) / "metadata.yaml").is_file()
