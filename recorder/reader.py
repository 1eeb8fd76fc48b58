"""``read_log``: an explog MCAP file back into the records that were written, bit for bit.

The file is read front to back by :mod:`recorder.mcap_scan`, which checks every CRC the file
has (chunks, attachments, data section, summary) and tells a file cut at its end (a killed
writer: ``truncated=True``, every whole chunk before the cut is read) from a damaged one
(refused). Since the writer ends a chunk after each step, every step in a whole chunk is whole.

Then the log's consistency is checked, and an inconsistent log is refused with one InputError
line: the run description and provenance attachments are present and agree with the metadata
record; step indices run 0, 1, 2, ... in order; every step has exactly one map, timing, path,
frontier and viewpoint message (and one prediction when it says so) and nothing belongs to a
step that is not there; each map's size, origin and cell size are the run's grid geometry;
scans and steps never go back in simulated time; at most one status record, after the last
step, whose step count is the number of steps; a complete file's statistics agree with what
was read.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.Grid_pb2 import Grid
from google.protobuf.message import DecodeError
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema, Statistics

from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry
from explorer.records import (
    RECORD_SCHEMA_VERSION,
    PredictionSet,
    Record,
    RunStart,
    RunSummary,
    ScanRecord,
    StateSnapshot,
    StepRecord,
    StepTimings,
)
from explorer.registry import prediction_metrics
from recorder import codec, schema, topics
from recorder.mcap_scan import CorruptLog, NotMcap, ScanState, scan
from recorder.provenance import has_run_id, run_id

_SUPPORTED_MAJOR = RECORD_SCHEMA_VERSION.split(".")[0]
# Display channels with exactly one message per step (the last two: per prediction step).
_STEP_SCOPED = (topics.POSE, topics.PATH, topics.FRONTIERS, topics.VIEWPOINTS, topics.FOV)
_PREDICTION_SCOPED = (topics.PRED_MEAN, topics.PRED_VARIANCE)

TRUNCATED = "truncated"
""":attr:`LogData.status` of a log whose writer died before its status record."""


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    schema_name: str
    message_count: int


@dataclass(frozen=True)
class LogData:
    """Everything in one explog log. Arrays are read-only views of the file's bytes."""

    path: Path
    start: RunStart
    steps: list[StepRecord]
    scans: list[ScanRecord]
    summary: RunSummary | None  # None if the writer died before its status record
    truncated: bool  # the file ends before its footer (writer killed)
    channels: Mapping[str, ChannelInfo]  # topic -> info, in channel id order
    provenance: Mapping[str, Any]  # explog/provenance.json: git, versions, cpu + caller's keys
    start_time_s: float = 0.0  # simulated time of the first and last message (log time - epoch)
    end_time_s: float = 0.0
    _order: tuple[tuple[str, int], ...] = field(default=(), repr=False)

    @property
    def status(self) -> str:
        """The run's :class:`~explorer.records.RunStatus`; ``TRUNCATED`` if no status record
        survived."""
        return self.summary.status if self.summary is not None else TRUNCATED

    @property
    def metadata(self) -> dict[str, str]:
        """The run description and provenance flattened to strings (JSON for structures), as
        the unchecked metadata record of schema 1.x held them; both come from checked
        attachments here."""
        start = self.start
        flat: dict[str, Any] = {
            "record_schema_version": start.record_schema_version,
            "config": dict(start.config),
            "seed": start.config.get("seed", ""),
            "method": start.config.get("method", ""),
            "env_path": start.config.get("env_path", ""),
            "plan_json": start.plan_json,
            "geometry": start.geometry.to_dict(),
            "metrics": list(start.metrics),
            **dict(start.inputs),
            **dict(self.provenance),
        }
        return {k: v if isinstance(v, str) else json.dumps(v) for k, v in flat.items()}

    @property
    def complete(self) -> bool:
        """The file has its footer and its status record: the whole run is here."""
        return not self.truncated and self.summary is not None

    def records(self) -> Iterator[Record]:
        """The records in the order they were written (what a rollout yielded)."""
        yield self.start
        for kind, index in self._order:
            yield self.scans[index] if kind == "scan" else self.steps[index]
        if self.summary is not None:
            yield self.summary


def _damaged(path: Path, why: str) -> InputError:
    return InputError(f"{path}: damaged log ({why}); it cannot be trusted, rerun the run")


def _inconsistent(path: Path, why: str) -> InputError:
    return InputError(f"{path}: inconsistent log ({why}); it was not written by explog run")


def _check_version(path: Path, version: str) -> None:
    major = version.split(".")[0]
    if major == _SUPPORTED_MAJOR:
        return
    if major.isdigit() and int(major) < int(_SUPPORTED_MAJOR):
        raise InputError(
            f"{path}: log schema {version} is older than this explog reads "
            f"({_SUPPORTED_MAJOR}.x: checksummed run description); regenerate the log with "
            f"explog run, or read it with the explog version that wrote it"
        )
    raise InputError(
        f"{path}: log schema version {version or '?'} is not readable by this explog "
        f"(reads {_SUPPORTED_MAJOR}.x); use the explog version that wrote it"
    )


def _json_object(path: Path, name: str, data: bytes) -> dict[str, Any]:
    try:
        content = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise _inconsistent(path, f"attachment {name} is not JSON: {exc}") from None
    if not isinstance(content, dict):
        raise _inconsistent(path, f"attachment {name} is not a JSON object")
    return content


def _start_from_description(path: Path, run: Mapping[str, Any]) -> RunStart:
    version = run.get("record_schema_version")
    if not isinstance(version, str):
        raise _inconsistent(path, "run description has no record_schema_version")
    _check_version(path, version)
    try:
        config, inputs = run["config"], run.get("inputs", {})
        if not isinstance(config, dict) or not isinstance(inputs, dict):
            raise TypeError("config and inputs must be JSON objects")
        metrics = run["metrics"]
        if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
            raise TypeError("metrics must be a list of names")
        plan_json = run["plan_json"]
        if not isinstance(plan_json, str):
            raise TypeError("plan_json must be a string")
        geometry = GridGeometry(**run["geometry"])
        if not (geometry.height > 0 and geometry.width > 0 and geometry.resolution_m > 0):
            raise ValueError(f"geometry {run['geometry']} is empty")
        start = RunStart.of(
            config,
            plan_json=plan_json,
            geometry=geometry,
            metrics=tuple(metrics),
            record_schema_version=version,
        )
        return replace(start, inputs={str(k): str(v) for k, v in inputs.items()})
    except (KeyError, TypeError, ValueError) as exc:
        raise _inconsistent(path, f"run description is incomplete ({exc})") from None


class _Collector:
    """Pairs each step's messages (by step index) as they stream by, refusing duplicates."""

    def __init__(self, path: Path, start: RunStart, run_id: bytes) -> None:
        self.path = path
        self.geometry = start.geometry
        self.run_id = run_id  # b"" for logs before record schema 2.1
        self.metrics = frozenset(start.metrics)
        self.predicts = bool(self.metrics & set(prediction_metrics()))
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.counts: Counter[int] = Counter()
        self.grids: dict[int, Grid] = {}
        self.predictions: dict[int, Any] = {}  # explog.Prediction, decoded with its step's map
        self.timings: dict[int, StepTimings] = {}
        self.snapshots: dict[int, StateSnapshot] = {}
        self.scoped: dict[str, Counter[int]] = {
            t: Counter() for t in (*_STEP_SCOPED, *_PREDICTION_SCOPED)
        }
        self.step_msgs: list[Any] = []
        self.scans: list[ScanRecord] = []
        self.order: list[tuple[str, int]] = []
        self.status: Any = None
        self.wall_time_s = float("nan")
        self.wall_seen = False
        self.first_ns: int | None = None
        self.last_ns = 0
        self.last_sim_time_s = 0.0
        self.last_scan_step = -1
        self.messages = 0

    def _bad(self, why: str) -> InputError:
        return _inconsistent(self.path, why)

    def _time(self, sim_time_s: float, what: str) -> None:
        if not sim_time_s >= self.last_sim_time_s:  # also refuses NaN
            raise self._bad(f"{what} at {sim_time_s} s follows {self.last_sim_time_s} s")
        self.last_sim_time_s = sim_time_s

    def channel(self, c: Channel) -> None:
        known = self.channels.get(c.id)
        if known is not None and (known.topic, known.schema_id) != (c.topic, c.schema_id):
            raise self._bad(f"channel {c.id} registered twice ({known.topic}, {c.topic})")
        if known is None and c.topic in {k.topic for k in self.channels.values()}:
            raise self._bad(f"two channels named {c.topic}")
        self.channels[c.id] = c

    def message(self, m: Message) -> None:
        channel = self.channels.get(m.channel_id)
        if channel is None:
            raise self._bad(f"message on unknown channel {m.channel_id}")
        self.counts[m.channel_id] += 1
        self.messages += 1
        self.first_ns = m.log_time if self.first_ns is None else min(self.first_ns, m.log_time)
        self.last_ns = max(self.last_ns, m.log_time)
        topic = channel.topic
        if topic not in topics.ALL_SCHEMAS:
            return  # foreign channels are counted and skipped
        if self.status is not None and topic != topics.TIMING:
            raise self._bad(f"{topic} message after the status record")
        data = m.data
        if topic == topics.STEP:
            msg = schema.Step.FromString(data)
            expected = len(self.step_msgs)
            if msg.step != expected:
                raise self._bad(f"step {msg.step} where step {expected} was due")
            self._same_run(msg.run_id, f"step {msg.step}")
            names = {m.metric for m in msg.metrics}
            if not names <= self.metrics:
                other = sorted(names - self.metrics)[0]
                raise _damaged(
                    self.path,
                    f"step {msg.step} holds metric {other!r}, which the run description "
                    "does not compute",
                )
            if msg.has_prediction and not self.predicts:
                raise _damaged(
                    self.path,
                    f"step {msg.step} has a prediction, the run description's metrics need none",
                )
            self._time(msg.sim_time_s, f"step {msg.step}")
            for t, counter in self.scoped.items():
                due = 1 if t in _STEP_SCOPED or msg.has_prediction else 0
                if counter[msg.step] != due:
                    raise self._bad(f"step {msg.step} has {counter[msg.step]} {t} messages")
            if msg.step not in self.grids or msg.step not in self.timings:
                raise self._bad(f"step {msg.step} has no /map or no timing message")
            if msg.has_prediction != (msg.step in self.predictions):
                raise self._bad(f"step {msg.step} and its prediction message disagree")
            self.step_msgs.append(msg)
            self.order.append(("step", len(self.step_msgs) - 1))
        elif topic == topics.SCAN:
            scan = codec.decode_scan(schema.Scan.FromString(data))
            self._time(scan.sim_time_s, "scan")
            if scan.step < self.last_scan_step or scan.step > len(self.step_msgs):
                raise self._bad(f"scan of step {scan.step} after {len(self.step_msgs)} steps")
            self.last_scan_step = scan.step
            self.scans.append(scan)
            self.order.append(("scan", len(self.scans) - 1))
        elif topic == topics.MAP:
            self._claim(m.sequence, self.grids, Grid.FromString(data), "/map")
        elif topic == topics.SNAPSHOT:
            msg = schema.Snapshot.FromString(data)
            if msg.step != m.sequence:
                raise self._bad(f"snapshot of step {msg.step} sent as step {m.sequence}")
            self._same_run(msg.run_id, f"the snapshot of step {msg.step}")
            self._claim(msg.step, self.snapshots, codec.decode_snapshot(msg), topic)
        elif topic == topics.PREDICTION:
            msg = schema.Prediction.FromString(data)
            self._claim(msg.step, self.predictions, msg, topic)
        elif topic == topics.TIMING:
            msg = schema.Timing.FromString(data)
            if msg.step < 0:
                if self.wall_seen or self.status is None:
                    raise self._bad("run wall-time record repeated or before the status")
                self.wall_seen = True
                self.wall_time_s = codec.decode_wall_time(msg)
            else:
                self._claim(msg.step, self.timings, codec.decode_timing(msg), topic)
        elif topic == topics.STATUS:
            self.status = schema.Status.FromString(data)
            self._same_run(self.status.run_id, "the status record")
        elif topic in self.scoped:
            self._pending(m.sequence, topic)
            self.scoped[topic][m.sequence] += 1

    def _same_run(self, found: bytes, what: str) -> None:
        if found != self.run_id:
            raise _damaged(
                self.path,
                f"{what} belongs to run {found.hex() or 'none'}, the run description to run "
                f"{self.run_id.hex() or 'none'}: a description from another log",
            )

    def _pending(self, step: int, topic: str) -> None:
        if step != len(self.step_msgs):
            raise self._bad(
                f"{topic} message of step {step} while step {len(self.step_msgs)} was being written"
            )

    def _claim(self, step: int, into: dict[int, Any], value: Any, topic: str) -> None:
        self._pending(step, topic)
        if step in into:
            raise self._bad(f"two {topic} messages for step {step}")
        into[step] = value

    def finish(self, statistics: Statistics | None) -> None:
        """Whole-log checks, once every message was read."""
        n = len(self.step_msgs)
        held_by_step = (
            ("/map", self.grids),
            ("prediction", self.predictions),
            ("timing", self.timings),
            ("snapshot", self.snapshots),
        )
        for name, held in held_by_step:
            extra = sorted(set(held) - set(range(n)))
            if extra:
                raise self._bad(f"{name} message of step {extra[0]} without its step")
        if self.status is not None and self.status.decision_steps != n:
            raise self._bad(
                f"status record says {self.status.decision_steps} steps, the log holds {n}"
            )
        if statistics is not None:
            counts = {cid: self.counts[cid] for cid in statistics.channel_message_counts}
            if statistics.message_count != self.messages or counts != dict(
                statistics.channel_message_counts
            ):
                raise _damaged(
                    self.path,
                    f"summary counts {statistics.message_count} messages, the file holds "
                    f"{self.messages}",
                )

    def steps(self) -> list[StepRecord]:
        out: list[StepRecord] = []
        g = self.geometry
        for msg in self.step_msgs:
            grid = self.grids[msg.step]
            log_odds, observed = codec.decode_grid(grid)
            if log_odds.shape != (g.height, g.width):
                raise self._bad(
                    f"map of step {msg.step} is {log_odds.shape[0]} x {log_odds.shape[1]} cells,"
                    f" the run's grid {g.height} x {g.width}"
                )
            origin = (grid.pose.position.x, grid.pose.position.y, grid.cell_size.x)
            if origin != (g.origin_x_m, g.origin_y_m, g.resolution_m):
                raise self._bad(f"map of step {msg.step} is not placed on the run's grid")
            prediction: PredictionSet | None = None
            prediction_msg = self.predictions.get(msg.step)
            if prediction_msg is not None:
                prediction = codec.decode_prediction(prediction_msg, observed)
            timings = self.timings[msg.step]
            step = codec.decode_step(msg, log_odds, observed, prediction, timings)
            snapshot = self.snapshots.get(msg.step)
            out.append(step if snapshot is None else replace(step, snapshot=snapshot))
        return out


def read_log(path: Path | str) -> LogData:
    """Read an explog MCAP log (``.mcap`` or a killed run's ``.mcap.partial``).

    Raises InputError (one line) for a file that is not MCAP, an MCAP file without explog's run
    description, a damaged file (any CRC or framing error before its end), an inconsistent
    log, or a log of another major schema version (an older one is named as such).
    """
    path = Path(path)
    if path.is_dir() and (path / "metadata.yaml").is_file():
        from recorder.ros2_storage import not_a_log

        raise not_a_log(path)
    if not path.is_file():
        if path.is_dir():
            raise InputError(f"{path} is a directory, not a log file; pass one .mcap file")
        if path.exists():
            raise InputError(
                f"{path} is not a regular file (a FIFO, socket or device); pass an .mcap file"
            )
        raise FileNotFoundError(2, "no such log file", str(path))
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read the log ({exc.strerror or exc})") from None
    state = ScanState()
    meta: dict[str, str] | None = None
    attachments: dict[str, bytes] = {}
    start: RunStart | None = None
    provenance: dict[str, Any] = {}
    collector: _Collector | None = None
    statistics: Statistics | None = None
    pending: list[Channel | Schema] = []
    header_seen = False
    header: Header | None = None
    try:
        for record in scan(data, state):
            if isinstance(record, Header):
                if header_seen:
                    raise _inconsistent(path, "two MCAP headers")
                header_seen = True
                header = record
            elif not header_seen:
                raise _damaged(path, f"{type(record).__name__} record before the header")
            elif isinstance(record, Metadata) and record.name == topics.METADATA_NAME:
                if meta is not None:
                    raise _inconsistent(path, "two explog metadata records")
                meta = dict(record.metadata)
                _check_version(path, meta.get("record_schema_version", ""))
            elif isinstance(record, Attachment) and record.name in topics.ATTACHMENTS:
                if start is not None or record.name in attachments:
                    raise _inconsistent(path, f"attachment {record.name} repeated or late")
                attachments[record.name] = bytes(record.data)
            elif isinstance(record, Schema | Channel):
                if collector is None:
                    pending.append(record)
                elif isinstance(record, Schema):
                    collector.schemas[record.id] = record
                else:
                    collector.channel(record)
            elif isinstance(record, Message):
                if collector is None:
                    start, provenance, expected_id = _describe(path, meta, attachments)
                    collector = _Collector(path, start, expected_id)
                    for r in pending:
                        if isinstance(r, Schema):
                            collector.schemas[r.id] = r
                        else:
                            collector.channel(r)
                collector.message(record)
            elif isinstance(record, Statistics):
                statistics = record
    except NotMcap as exc:
        raise InputError(
            f"{path}: not an MCAP file ({exc}); pass a .mcap log written by explog run"
        ) from None
    except CorruptLog as exc:
        _refuse_foreign(path, header, meta, attachments)
        raise _damaged(path, str(exc)) from None
    except InputError:
        _refuse_foreign(path, header, meta, attachments)
        raise
    except (DecodeError, UnicodeDecodeError) as exc:
        raise _damaged(path, f"a message does not decode: {exc}") from None
    if not header_seen:
        raise InputError(f"{path}: MCAP file cut off before its header; nothing to read")
    if collector is None:  # no message at all: the run description alone
        _refuse_foreign(path, header, meta, attachments)
        if meta is None and not attachments:
            if state.truncated:
                raise InputError(
                    f"{path}: MCAP file cut off before its explog metadata; nothing to read"
                )
            raise InputError(
                f"{path}: MCAP file without explog metadata; pass a log written by explog run"
            )
        start, provenance, expected_id = _describe(path, meta, attachments)
        collector = _Collector(path, start, expected_id)
        for r in pending:
            if isinstance(r, Schema):
                collector.schemas[r.id] = r
            else:
                collector.channel(r)
    assert start is not None
    if state.data_end_seen and not state.data_crc_checked:
        raise _damaged(path, "data end record without its data section CRC")
    for channel in collector.channels.values():
        expected = topics.ALL_SCHEMAS.get(channel.topic)
        got = collector.schemas.get(channel.schema_id)
        if expected is not None and (got is None or got.name != expected):
            found = got.name if got is not None else "none"
            raise _inconsistent(path, f"{channel.topic} has schema {found}, expected {expected}")
    if not state.truncated and collector.status is None:
        raise _inconsistent(path, "a complete file without a status record")
    collector.finish(statistics if not state.truncated else None)
    try:
        steps = collector.steps()
        summary = None
        if collector.status is not None:
            summary = codec.decode_status(
                collector.status,
                collector.wall_time_s,
                observable=codec.schema_since(start.record_schema_version, codec.OBSERVABLE_SINCE),
            )
    except DecodeError as exc:
        raise _damaged(path, f"a message does not decode: {exc}") from None
    channels = {}
    for cid in sorted(collector.channels):
        channel = collector.channels[cid]
        schema_record = collector.schemas.get(channel.schema_id)
        channels[channel.topic] = ChannelInfo(
            topic=channel.topic,
            schema_name=schema_record.name if schema_record is not None else "",
            message_count=collector.counts[cid],
        )
    epoch_ns = topics.EPOCH_NS
    return LogData(
        path=path,
        start=start,
        steps=steps,
        scans=collector.scans,
        summary=summary,
        truncated=state.truncated,
        channels=channels,
        provenance=provenance,
        start_time_s=((collector.first_ns or epoch_ns) - epoch_ns) / 1e9,
        end_time_s=max(collector.last_ns - epoch_ns, 0) / 1e9,
        _order=tuple(collector.order),
    )


def _refuse_foreign(
    path: Path, header: Header | None, meta: Mapping[str, str] | None, attachments: Mapping
) -> None:
    """Say what another writer's MCAP file is (a ROS 2 bag's, ...) instead of calling it a
    damaged log: its header names another profile or library and nothing of explog's run
    description was read (a damaged explog header is still a damaged log: its metadata and
    attachments come before the data section's CRC fails)."""
    if header is None or meta is not None or attachments:
        return
    if (header.profile, header.library) != (topics.PROFILE, topics.LIBRARY):
        from recorder.ros2_storage import not_a_log

        raise not_a_log(path, profile=header.profile, library=header.library)


def _describe(
    path: Path, meta: Mapping[str, str] | None, attachments: Mapping[str, bytes]
) -> tuple[RunStart, dict[str, Any], bytes]:
    """The RunStart, provenance and the run id that every step must carry (b"" before
    record schema 2.1), from the attachments, once both were read."""
    if meta is None:
        if not attachments:
            raise InputError(
                f"{path}: MCAP file without explog metadata; pass a log written by explog run"
            )
        raise _inconsistent(path, "attachments without the explog metadata record")
    missing = [name for name in topics.ATTACHMENTS if name not in attachments]
    if missing:
        raise _inconsistent(path, f"no {missing[0]} attachment before the messages")
    run = _json_object(path, topics.RUN_ATTACHMENT, attachments[topics.RUN_ATTACHMENT])
    start = _start_from_description(path, run)
    if start.record_schema_version != meta.get("record_schema_version"):
        raise _inconsistent(path, "metadata and run description name different schema versions")
    provenance = _json_object(
        path, topics.PROVENANCE_ATTACHMENT, attachments[topics.PROVENANCE_ATTACHMENT]
    )
    caller = provenance.pop("caller", {})
    if not isinstance(caller, dict):
        raise _inconsistent(path, "provenance caller fields are not a JSON object")
    if start.method not in start.metrics:
        raise _damaged(path, f"run description's method {start.method} is not among its metrics")
    expected = b""
    if has_run_id(start.record_schema_version):
        expected = run_id(start)
        if provenance.get("run_id") != expected.hex():
            raise _damaged(
                path,
                f"provenance names run {provenance.get('run_id') or 'none'}, the run "
                f"description is run {expected.hex()}: a provenance from another log",
            )
    return replace(start, provenance=caller), {**caller, **provenance}, expected
