"""The MCAP sink: one file, zstd chunks, message indexes, a summary, crash-safe at step boundaries.

Layout: header (fixed library string), the ``explog`` metadata record, then chunks. Every
channel is registered when the run starts, in the fixed order of :data:`recorder.topics.SCHEMAS`,
so channel ids never depend on the data. A chunk is closed, written and flushed to the OS
after every ``flush_every_steps`` decision steps (default 1): a step's messages are never split
over two chunks, and a killed process loses at most the scans and steps since the last flush.
The chunk size limit is set far above any step, so that only these flushes cut chunks.
Cost of the default: one zstd frame per step (a few hundred KB of map, compressed alone) and one
``write``/``flush`` system call per step, microseconds to a millisecond; ``fsync`` only at close.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO, Any

from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from explorer.records import Pose2D, RunStart, RunSummary, ScanRecord, StepRecord
from recorder import codec, display, schema, topics, wire
from recorder.provenance import (
    attachment_bytes,
    has_run_id,
    run_description,
    run_id,
    run_provenance,
)

_FOXGLOVE = {
    "foxglove.FrameTransform": FrameTransform,
    "foxglove.Grid": Grid,
    "foxglove.LaserScan": LaserScan,
    "foxglove.PoseInFrame": PoseInFrame,
    "foxglove.PosesInFrame": PosesInFrame,
    "foxglove.SceneUpdate": SceneUpdate,
}
_NO_SIZE_CUT = 1 << 40  # chunks end only at explicit flushes


def _schema_data(full_name: str) -> bytes:
    if full_name.startswith(schema.PACKAGE + "."):
        return schema.file_descriptor_set_bytes()
    return bytes(build_file_descriptor_set(_FOXGLOVE[full_name]).SerializeToString())


class McapSink:
    """Writes records to an MCAP file at ``path`` (the caller names and renames it).

    The file is created by :meth:`start`, together with the run's description: a run killed
    before its start leaves no file, rather than a header that no reader can use."""

    def __init__(self, path: Path, *, flush_every_steps: int = 1) -> None:
        if flush_every_steps < 1:
            raise ValueError(f"flush_every_steps must be >= 1, got {flush_every_steps}")
        self._path = Path(path)
        self._file: IO[bytes] | None = None
        self._flush_every = flush_every_steps
        self._steps_since_flush = 0
        self._channels: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._start: RunStart | None = None
        self._run_id = b""
        self._last_ns = 0
        self._scans: list[ScanRecord] = []
        self._scan_laser_ns = -1  # log time of the last scan's /scan (sensor.log_all_scans)
        self._closed = False

    def _open(self) -> None:
        self._file = open(self._path, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(
            self._file,
            chunk_size=_NO_SIZE_CUT,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._writer.start(profile=topics.PROFILE, library=topics.LIBRARY)

    def _register_channels(self) -> None:
        for topic, full_name in topics.SCHEMAS.items():
            self._register(topic, full_name)

    def _register(self, topic: str, full_name: str) -> None:
        schema_ids = self._schema_ids
        if full_name not in schema_ids:
            schema_ids[full_name] = self._writer.register_schema(
                name=full_name, encoding=SchemaEncoding.Protobuf, data=_schema_data(full_name)
            )
        self._channels[topic] = self._writer.register_channel(
            topic=topic,
            message_encoding=MessageEncoding.Protobuf,
            schema_id=schema_ids[full_name],
        )

    def _put(self, topic: str, message: Any, ns: int, sequence: int) -> None:
        data = (
            message if isinstance(message, bytes) else message.SerializeToString(deterministic=True)
        )
        self._last_ns = max(self._last_ns, ns)
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=ns,
            publish_time=ns,
            data=data,
            sequence=sequence & 0xFFFFFFFF,
        )

    def _tf(self, ns: int, step: int, pose: Pose2D) -> None:
        """/tf map -> base_link (every scan and step)."""
        x, y, yaw = float(pose.x_m), float(pose.y_m), float(pose.yaw_rad)
        robot = wire.frame_transform_bytes(ns, topics.FRAME_ID, topics.ROBOT_FRAME_ID, x, y, yaw)
        self._put(topics.TF, robot, ns, step)

    def _sensor_tf(self, ns: int, step: int) -> None:
        """/tf base_link -> camera_link, at every step: it is constant (the camera sits at the
        robot's centre), so repeating it at the scan rate would only cost bytes."""
        data = wire.frame_transform_bytes(
            ns, topics.ROBOT_FRAME_ID, topics.SENSOR_FRAME_ID, 0.0, 0.0, 0.0, z=0.02
        )
        self._put(topics.TF, data, ns, step)

    def start(self, start: RunStart) -> None:
        self._open()
        self._start = start
        # A record stream of an older schema (a rewritten old log) keeps its layout: no id.
        self._run_id = run_id(start) if has_run_id(start.record_schema_version) else b""
        # The description and provenance go into attachments, whose CRC the reader checks;
        # create/log time 0 keeps their bytes free of wall-clock values.
        contents = {
            topics.RUN_ATTACHMENT: run_description(start),
            topics.PROVENANCE_ATTACHMENT: run_provenance(start),
        }
        for name, content in contents.items():
            self._writer.add_attachment(
                create_time=0,
                log_time=0,
                name=name,
                media_type=topics.ATTACHMENT_MEDIA_TYPE,
                data=attachment_bytes(content),
            )
        self._writer.add_metadata(
            topics.METADATA_NAME,
            {
                "record_schema_version": start.record_schema_version,
                "attachments": ",".join(topics.ATTACHMENTS),
            },
        )
        self._register_channels()
        self.flush()  # the run's description survives a kill before the first step

    def scan(self, scan: ScanRecord) -> None:
        # Scans wait for the next step (or the end) and are then written in one tight loop:
        # they would land in the same chunk anyway, and a batch runs with warm caches, about
        # twice as fast as one scan at a time between simulation ticks.
        self._scans.append(scan)

    def _write_scans(self) -> None:
        for scan in self._scans:
            ns = codec.log_time_ns(scan.sim_time_s)
            p, k = scan.pose, int(scan.step)
            x, y, yaw = float(p.x_m), float(p.y_m), float(p.yaw_rad)
            data = wire.scan_bytes(k, float(scan.sim_time_s), x, y, yaw, float(scan.coverage))
            if scan.ranges_m is not None:  # sensor.log_all_scans
                data += codec.scan_ranges_bytes(scan.ranges_m)
            self._put(topics.SCAN, data, ns, k)
            self._tf(ns, k, p)
            if scan.ranges_m is not None:
                self._laser_scan(scan.ranges_m, ns, k, of_scan=True)
        self._scans.clear()

    def _laser_scan(self, ranges_m: Any, ns: int, step: int, *, of_scan: bool = False) -> None:
        """/scan at ``ns``. With sensor.log_all_scans (``of_scan``) every scan has one, and a
        decision step's scan is the scan written just before it at the same time: the step
        then adds none. The first scan's also gets the (constant) camera transform, so that a
        viewer can place the scans before the first decision step."""
        assert self._start is not None
        if of_scan:
            if self._scan_laser_ns < 0:
                self._sensor_tf(ns, step)
            self._scan_laser_ns = ns
        elif ns == self._scan_laser_ns:
            return
        scan = display.laser_scan_message(ranges_m, self._start.fov_rad, ns)
        self._put(topics.LASER_SCAN, scan, ns, step)

    def step(self, step: StepRecord) -> None:
        start = self._start
        assert start is not None, "RunStart comes first"
        self._write_scans()
        ns = codec.log_time_ns(step.sim_time_s)
        k = int(step.step)
        geometry = start.geometry
        self._put(topics.TIMING, codec.encode_timing(k, step.timings_s), ns, k)
        self._put(topics.MAP, codec.encode_grid(step, geometry, ns), ns, k)
        if step.snapshot is not None:
            if topics.SNAPSHOT not in self._channels:  # optional: registered when first used
                self._register(topics.SNAPSHOT, topics.OPTIONAL_SCHEMAS[topics.SNAPSHOT])
            snapshot = codec.encode_snapshot(step.snapshot)
            snapshot.run_id = self._run_id
            self._put(topics.SNAPSHOT, snapshot, ns, k)
        # /robot/pose only at steps: /tf and /explog/scan carry the pose at the scan rate.
        p = step.pose
        x, y, yaw = float(p.x_m), float(p.y_m), float(p.yaw_rad)
        self._put(topics.POSE, wire.pose_in_frame_bytes(ns, topics.FRAME_ID, x, y, yaw), ns, k)
        self._tf(ns, k, p)
        self._sensor_tf(ns, k)
        self._put(topics.PATH, display.path_message(step.path_xy_m, ns), ns, k)
        self._put(topics.FRONTIERS, display.frontiers_message(step, geometry, ns), ns, k)
        viewpoints = display.viewpoints_message(step, start.method, start.n_yaws, ns)
        self._put(topics.VIEWPOINTS, viewpoints, ns, k)
        fov = display.fov_message(start.fov_rad, start.max_range_m, start.robot_radius_m, ns)
        self._put(topics.FOV, fov, ns, k)
        if step.prediction is not None:
            prediction = codec.encode_prediction(k, step.prediction, step.observed)
            self._put(topics.PREDICTION, prediction, ns, k)
            mean, variance = display.prediction_grids(step, geometry, ns)
            self._put(topics.PRED_MEAN, mean, ns, k)
            self._put(topics.PRED_VARIANCE, variance, ns, k)
            areas = display.prediction_areas_message(step, geometry, ns)
            self._put(topics.PRED_AREAS, areas, ns, k)
        if step.scan_ranges_m is not None:
            self._laser_scan(step.scan_ranges_m, ns, k)
        message = codec.encode_step(step)
        message.run_id = self._run_id
        self._put(topics.STEP, message, ns, k)
        self._steps_since_flush += 1
        if self._steps_since_flush >= self._flush_every:
            self.flush()

    def summary(self, summary: RunSummary) -> None:
        self._write_scans()
        ns = max(self._last_ns, codec.log_time_ns(summary.exploration_time_s))
        status = codec.encode_status(summary)
        status.run_id = self._run_id
        self._put(topics.STATUS, status, ns, 0)
        self._put(topics.TIMING, codec.encode_wall_time(summary.wall_time_s), ns, 0)
        self.flush()

    def flush(self) -> None:
        """End the chunk in progress and hand everything to the OS (no fsync)."""
        if self._file is None:
            return
        self._writer.flush()
        self._steps_since_flush = 0

    def close(self) -> None:
        """Write the summary section and footer, fsync, close. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._file is None:
            return  # never started: no file
        try:
            self._write_scans()
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
