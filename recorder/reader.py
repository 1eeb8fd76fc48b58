"""``read_log``: an explog MCAP file back into the records that were written, bit for bit.

The file is always read front to back with mcap's streaming reader (CRCs checked), which needs
no summary section: a log whose writer was killed reads the same way, up to the last complete
chunk, and says ``truncated=True``. Since the writer ends a chunk after each step, every step
in a complete chunk is whole.
"""

from __future__ import annotations

import json
import struct
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zstandard
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from google.protobuf.message import DecodeError
from mcap.exceptions import InvalidMagic, McapError
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from explorer.errors import InputError
from explorer.mapping.grid import GridGeometry
from explorer.records import (
    RECORD_SCHEMA_VERSION,
    PredictionSet,
    Record,
    RunStart,
    RunSummary,
    ScanRecord,
    StepRecord,
    StepTimings,
)
from recorder import codec, schema, topics

_SUPPORTED_MAJOR = RECORD_SCHEMA_VERSION.split(".")[0]
# What a cut-off file raises somewhere inside the last, incomplete record.
_TRUNCATION_ERRORS = (McapError, CRCValidationError, struct.error, zstandard.ZstdError, EOFError)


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
    metadata: Mapping[str, str]  # the raw "explog" metadata record (versions, git, cpu, ...)
    start_time_s: float = 0.0  # simulated time of the first and last message (log time - epoch)
    end_time_s: float = 0.0
    _order: tuple[tuple[str, int], ...] = field(default=(), repr=False)

    @property
    def status(self) -> str:
        """The run's :class:`~explorer.records.RunStatus`; ``TRUNCATED`` if no status record
        survived."""
        return self.summary.status if self.summary is not None else TRUNCATED

    def records(self) -> Iterator[Record]:
        """The records in the order they were written (what a rollout yielded)."""
        yield self.start
        for kind, index in self._order:
            yield self.scans[index] if kind == "scan" else self.steps[index]
        if self.summary is not None:
            yield self.summary


def _start_from_metadata(path: Path, meta: Mapping[str, str]) -> RunStart:
    version = meta.get("record_schema_version", "")
    if version.split(".")[0] != _SUPPORTED_MAJOR:
        raise InputError(
            f"{path}: log schema version {version or '?'} is not readable by this explog "
            f"(reads {_SUPPORTED_MAJOR}.x); use the explog version that wrote it"
        )
    try:
        return RunStart.of(
            json.loads(meta["config"]),
            plan_json=meta["plan_json"],
            geometry=GridGeometry(**json.loads(meta["geometry"])),
            metrics=tuple(json.loads(meta["metrics"])),
            record_schema_version=version,
            provenance=json.loads(meta.get("provenance", "{}")),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: explog metadata is incomplete or corrupt ({exc})") from None


class _Collector:
    """Pairs each step's messages (by the MCAP sequence = step index) as they stream by."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.counts: Counter[int] = Counter()
        self.grids: dict[int, Grid] = {}
        self.predictions: dict[int, Any] = {}  # explog.Prediction, decoded with its step's map
        self.timings: dict[int, StepTimings] = {}
        self.step_msgs: list[Any] = []
        self.scans: list[ScanRecord] = []
        self.order: list[tuple[str, int]] = []
        self.status: Any = None
        self.wall_time_s = float("nan")
        self.first_ns: int | None = None
        self.last_ns = 0

    def message(self, m: Message) -> None:
        channel = self.channels.get(m.channel_id)
        if channel is None:
            raise InputError(f"{self.path}: message on unknown channel {m.channel_id}")
        self.counts[m.channel_id] += 1
        self.first_ns = m.log_time if self.first_ns is None else min(self.first_ns, m.log_time)
        self.last_ns = max(self.last_ns, m.log_time)
        topic = channel.topic
        if topic not in topics.SCHEMAS:
            return  # foreign channels are counted and skipped
        data = m.data
        if topic == topics.STEP:
            self.step_msgs.append(schema.Step.FromString(data))
            self.order.append(("step", len(self.step_msgs) - 1))
        elif topic == topics.SCAN:
            self.scans.append(codec.decode_scan(schema.Scan.FromString(data)))
            self.order.append(("scan", len(self.scans) - 1))
        elif topic == topics.MAP:
            self.grids[m.sequence] = Grid.FromString(data)
        elif topic == topics.PREDICTION:
            msg = schema.Prediction.FromString(data)
            self.predictions[msg.step] = msg
        elif topic == topics.TIMING:
            msg = schema.Timing.FromString(data)
            if msg.step < 0:
                self.wall_time_s = codec.decode_wall_time(msg)
            else:
                self.timings[msg.step] = codec.decode_timing(msg)
        elif topic == topics.STATUS:
            self.status = schema.Status.FromString(data)

    def steps(self) -> tuple[list[StepRecord], list[tuple[str, int]]]:
        """Whole steps only; the order list re-indexed to them."""
        out: list[StepRecord] = []
        index: dict[int, int] = {}
        for k, msg in enumerate(self.step_msgs):
            grid = self.grids.get(msg.step & 0xFFFFFFFF)
            prediction_msg = self.predictions.get(msg.step)
            if grid is None or (msg.has_prediction and prediction_msg is None):
                continue  # cannot happen with chunk-per-step writing; be safe anyway
            log_odds, observed = codec.decode_grid(grid)
            prediction: PredictionSet | None = None
            if prediction_msg is not None:
                prediction = codec.decode_prediction(prediction_msg, observed)
            timings = self.timings.get(msg.step, StepTimings())
            index[k] = len(out)
            out.append(codec.decode_step(msg, log_odds, observed, prediction, timings))
        order = [
            (kind, index[i]) if kind == "step" else (kind, i)
            for kind, i in self.order
            if kind == "scan" or i in index
        ]
        return out, order


def _records(path: Path) -> Iterator[Any]:
    with open(path, "rb") as f:
        yield from StreamReader(f, validate_crcs=True).records


def read_log(path: Path | str) -> LogData:
    """Read an explog MCAP log (``.mcap`` or a killed run's ``.mcap.partial``).

    Raises InputError for a file that is not MCAP, an MCAP file without explog metadata, or an
    explog log of an unknown major schema version.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(2, "no such log file", str(path))
    meta: dict[str, str] | None = None
    start: RunStart | None = None
    collector = _Collector(path)
    truncated = True
    header_seen = False
    records = _records(path)
    try:
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except _TRUNCATION_ERRORS as exc:
                if not header_seen:
                    why = "bad magic bytes" if isinstance(exc, InvalidMagic) else "no header"
                    raise InputError(
                        f"{path}: not an MCAP file ({why}); pass a .mcap log written by explog run"
                    ) from None
                break  # cut off inside a record: keep what came before
            if isinstance(record, Header):
                header_seen = True
            elif isinstance(record, Metadata) and record.name == topics.METADATA_NAME:
                meta = dict(record.metadata)
                start = _start_from_metadata(path, meta)
            elif isinstance(record, Schema):
                collector.schemas[record.id] = record
            elif isinstance(record, Channel):
                collector.channels[record.id] = record
            elif isinstance(record, Message):
                if meta is None:
                    break  # messages before any explog metadata: not an explog log
                collector.message(record)
            elif isinstance(record, Footer):
                truncated = False
    except DecodeError as exc:
        raise InputError(f"{path}: corrupt explog message ({exc})") from None
    finally:
        records.close()  # type: ignore[attr-defined]
    if meta is None or start is None:
        if truncated and not collector.channels:
            raise InputError(
                f"{path}: MCAP file cut off before its explog metadata; nothing to read"
            )
        raise InputError(
            f"{path}: MCAP file without explog metadata; pass a log written by explog run"
        )
    for channel in collector.channels.values():
        expected = topics.SCHEMAS.get(channel.topic)
        got = collector.schemas.get(channel.schema_id)
        if expected is not None and got is not None and got.name != expected:
            raise InputError(f"{path}: {channel.topic} has schema {got.name}, expected {expected}")
    steps, order = collector.steps()
    summary = None
    if collector.status is not None:
        summary = codec.decode_status(collector.status, collector.wall_time_s)
    channels = {}
    for cid in sorted(collector.channels):
        channel = collector.channels[cid]
        schema_record = collector.schemas.get(channel.schema_id)
        channels[channel.topic] = ChannelInfo(
            topic=channel.topic,
            schema_name=schema_record.name if schema_record is not None else "",
            message_count=collector.counts[cid],
        )
    epoch_ns = 0 if start.record_schema_version == "1.0" else topics.EPOCH_NS
    return LogData(
        path=path,
        start=start,
        steps=steps,
        scans=collector.scans,
        summary=summary,
        truncated=truncated,
        channels=channels,
        metadata=meta,
        start_time_s=((collector.first_ns or epoch_ns) - epoch_ns) / 1e9,
        end_time_s=max(collector.last_ns - epoch_ns, 0) / 1e9,
        _order=tuple(order),
    )
