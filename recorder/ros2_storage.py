"""A rosbag2 folder's files: the MCAP storage file and ``metadata.yaml``, written and read
with their checksums.

Written with the ``mcap`` package's writer, as rosbag2's MCAP storage plugin writes them:
profile ``ros2``; one schema per message type (encoding ``ros2msg``, the message definition
with its dependencies, as ``ros2 bag record`` stores it); channels in ``cdr`` with
``offered_qos_profiles`` and ``topic_type_hash`` metadata; a ``rosbag2`` metadata record
holding the serialised bag information. Unlike rosbags' MCAP writer (chunk CRC 0, no
compression), every chunk has its CRC and is zstd-compressed, the data section and the summary
have theirs: damage is detected. ``metadata.yaml`` is rosbag2's version 8 (Jazzy).

Reading (:func:`read_topic`) goes through the file front to back with explog's strict scanner
(:mod:`recorder.mcap_scan`), which checks every CRC there is and does not trust the indexes, so
a bag read here is either the bag that was written or refused. A bag without CRCs (SQLite3
storage, or an MCAP file written by rosbags) is read too, and the result says that damage
there cannot be detected. Every failure of reading is one :class:`InputError` line
("damaged bag: ...").
"""

from __future__ import annotations

import json
import mmap
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from explorer.errors import InputError

BAG_VERSION = 8
"""rosbag2's metadata version (Jazzy's): QoS profiles as a YAML string, ``ros_distro``."""
ROS_DISTRO = "jazzy"
"""The distribution whose message definitions the bag's messages follow."""
LIBRARY = "explog-recorder ros2"
"""The MCAP header's library of bags explog writes (they always have every CRC)."""

_QOS_KEYS = (
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
)


def latched_qos_yaml() -> str:
    """rosbag2 v8's offered_qos_profiles of a latched topic (keep last 1, reliable, transient
    local), as ``ros2 bag record`` writes it."""
    import yaml

    def zero() -> dict[str, int]:  # a fresh one each time: no YAML anchors
        return {"sec": 0, "nsec": 0}

    # rclcpp's enum values: KEEP_LAST 1, RELIABLE 1, TRANSIENT_LOCAL 1, AUTOMATIC 1
    values = (1, 1, 1, 1, zero(), zero(), 1, zero(), False)
    profile = dict(zip(_QOS_KEYS, values, strict=True))
    return str(yaml.safe_dump([profile], sort_keys=False)).strip()


class BagFileWriter:
    """Writes ``folder/STEM.mcap`` and then ``folder/metadata.yaml`` into an existing folder.

    ``topics`` maps each topic to its message type and whether it is latched; ``typestore``
    (rosbags') gives the message definitions and type hashes. :meth:`write` takes CDR bytes.
    """

    def __init__(
        self,
        folder: Path,
        stem: str,
        topics: Mapping[str, tuple[str, bool]],
        typestore: Any,
    ) -> None:
        from mcap.writer import CompressionType, IndexType, Writer

        self.folder = Path(folder)
        self.file_name = f"{stem}.mcap"
        self._file: BinaryIO = open(self.folder / self.file_name, "xb")  # noqa: SIM115
        self._writer = Writer(
            self._file,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._writer.start(profile="ros2", library=LIBRARY)
        self._types: dict[str, str] = {}
        self._hashes: dict[str, str] = {}
        self._qos: dict[str, str] = {}
        self._channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        latched = latched_qos_yaml()
        for topic, (msgtype, is_latched) in topics.items():
            if msgtype not in schema_ids:
                msgdef, _ = typestore.generate_msgdef(msgtype, ros_version=2)
                schema_ids[msgtype] = self._writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=msgdef.encode()
                )
                self._hashes[msgtype] = typestore.hash_rihs01(msgtype)
            self._types[topic] = msgtype
            self._qos[topic] = latched if is_latched else ""
            self._channels[topic] = self._writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=schema_ids[msgtype],
                metadata={
                    "offered_qos_profiles": self._qos[topic],
                    "topic_type_hash": self._hashes[msgtype],
                },
            )
        self.counts: dict[str, int] = dict.fromkeys(topics, 0)
        self._first_ns: int | None = None
        self._last_ns = 0

    def write(self, topic: str, time_ns: int, cdr: bytes) -> None:
        """One message, stamped ``time_ns`` (log and publish time)."""
        self._writer.add_message(
            self._channels[topic], log_time=time_ns, data=cdr, publish_time=time_ns
        )
        self.counts[topic] += 1
        self._first_ns = time_ns if self._first_ns is None else min(self._first_ns, time_ns)
        self._last_ns = max(self._last_ns, time_ns)

    def close(self) -> None:
        """Finish the MCAP file (its summary and the bag information record) and write
        ``metadata.yaml`` beside it."""
        import yaml

        info = self._information()
        text = str(yaml.safe_dump(info, sort_keys=False))
        self._writer.add_metadata(
            "rosbag2", {"serialized_metadata": text, "ROS_DISTRO": ROS_DISTRO}
        )
        self._writer.finish()
        self._file.close()
        # Last, as rosbag2 does: a folder with metadata.yaml holds a finished storage file (the
        # exporter writes the folder under a temporary name and renames it when complete).
        body = yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
        (self.folder / "metadata.yaml").write_text(str(body), encoding="utf-8")

    def abort(self) -> None:
        """Close the file without finishing it (the caller removes the folder)."""
        self._file.close()

    def _information(self) -> dict[str, Any]:
        start = self._first_ns or 0
        duration = max(0, self._last_ns - start)
        total = sum(self.counts.values())
        return {
            "version": BAG_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": self._qos[topic],
                        "type_description_hash": self._hashes[msgtype],
                    },
                    "message_count": self.counts[topic],
                }
                for topic, msgtype in self._types.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [
                {
                    "path": self.file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }


@dataclass(frozen=True)
class TopicMessages:
    """What a bag holds on one topic (:func:`read_topic`)."""

    topics: dict[str, str]  # every topic of the bag -> its message type
    messages: list[tuple[int, bytes]]  # (bag time ns, CDR bytes) on the topic, in file order
    start_ns: int  # the bag's first message time
    unchecked: str  # "" when every CRC was checked; else why damage cannot be detected


def damaged(bag: Path, why: str) -> InputError:
    """The one-line refusal of a bag that cannot be read as written (``why`` may come from a
    library's multi-line message)."""
    return InputError(f"damaged bag: {bag}: {' '.join(why.split())}")


def _metadata(bag: Path) -> dict[str, Any]:
    import yaml

    text = (bag / "metadata.yaml").read_text(encoding="utf-8")
    if len(text) > 1 << 24:
        raise ValueError("metadata.yaml is over 16 MiB")
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise ValueError("rosbag2_bagfile_information is not a mapping")
    return info


def read_topic(bag: Path, topic: str, msgtype: str) -> TopicMessages:
    """The messages of ``msgtype`` on ``topic`` (all of them, in file order) and every topic's
    type; the whole bag is read (and, where it has CRCs, checked). InputError on any failure."""
    try:
        info = _metadata(bag)
        storage = str(info.get("storage_identifier", ""))
        compression = str(info.get("compression_mode", "") or "").lower()
        files = [bag / Path(str(p)).name for p in info["relative_file_paths"]]
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - YAML, keys, types: all mean a bad metadata.yaml
        why = f"metadata.yaml is not rosbag2's ({type(exc).__name__}: {exc})"
        raise damaged(bag, why) from None
    if storage == "mcap" and compression in ("", "none") and files:
        return _read_mcap(bag, files, topic, msgtype)
    why = (
        "SQLite3 storage has no checksums"
        if storage == "sqlite3"
        else f"{storage or 'unknown'} storage, compression {compression or 'none'}"
    )
    return _read_with_rosbags(bag, topic, msgtype, f"{why}: damage cannot be detected")


def _read_mcap(bag: Path, files: list[Path], topic: str, msgtype: str) -> TopicMessages:
    from mcap.records import Channel, Header, Message, Schema

    from recorder.mcap_scan import CorruptLog, NotMcap, ScanState, scan

    topics: dict[str, str] = {}
    wanted: set[int] = set()
    messages: list[tuple[int, bytes]] = []
    start_ns: int | None = None
    checked = unchecked = 0
    for path in files:
        schemas: dict[int, str] = {}
        state = ScanState()
        header: Header | None = None
        try:
            with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
                records = scan(data, state, require_crcs=False)
                try:
                    for record in records:
                        if isinstance(record, Header):
                            header = record
                        elif isinstance(record, Schema):
                            schemas[record.id] = record.name
                        elif isinstance(record, Channel):
                            name = schemas.get(record.schema_id, "")
                            topics.setdefault(record.topic, name)
                            if record.topic == topic and name == msgtype:
                                wanted.add(record.id)
                        elif isinstance(record, Message):
                            t = record.log_time
                            start_ns = t if start_ns is None else min(start_ns, t)
                            if record.channel_id in wanted:
                                messages.append((t, bytes(record.data)))
                finally:
                    records.close()  # releases its view of the mapping before it closes
        except (CorruptLog, NotMcap) as exc:
            raise damaged(bag, f"{path.name}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - OSError, mmap of an empty file, ...
            raise damaged(bag, f"{path.name}: {type(exc).__name__}: {exc}") from None
        if state.truncated:
            raise damaged(bag, f"{path.name} is cut short (no footer)")
        if header is None or header.profile != "ros2":
            profile = "no header" if header is None else f"profile {header.profile!r}"
            raise damaged(bag, f"{path.name} is not a ROS 2 bag's MCAP file ({profile})")
        if header.library == LIBRARY and (state.unchecked or not state.data_crc_checked):
            raise damaged(bag, f"{path.name} lacks some of the CRCs explog writes")
        checked += state.checked + int(state.data_crc_checked)
        unchecked += state.unchecked
    why = ""
    if unchecked or not checked:
        what = "has no CRCs" if not checked else "lacks some CRCs"
        why = f"its MCAP file {what} (as rosbags writes them): damage cannot be detected"
    return TopicMessages(topics, messages, start_ns or 0, why)


def _read_with_rosbags(bag: Path, topic: str, msgtype: str, why: str) -> TopicMessages:
    from rosbags.rosbag2 import Reader

    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises its own errors for every bad bag
        why = f"not readable as a ROS 2 bag ({type(exc).__name__}: {exc})"
        raise damaged(bag, why) from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        conns = [c for c in reader.connections if c.topic == topic and c.msgtype == msgtype]
        messages = [(t, bytes(raw)) for _, t, raw in reader.messages(connections=conns)]
        return TopicMessages(topics, messages, int(reader.start_time), why)
    except Exception as exc:  # noqa: BLE001
        raise damaged(bag, f"{type(exc).__name__}: {exc}") from None
    finally:
        reader.close()


def not_a_log(path: Path, *, profile: str | None = None, library: str = "") -> InputError:
    """The refusal of a ROS 2 bag folder (``profile`` None) or of a non-explog MCAP file (its
    header's profile and library) where an explog log was expected."""
    if profile is None:
        return InputError(
            f"{path}: a ROS 2 bag, not an explog log (`explog envs import {path}` reads its map)"
        )
    if profile == "ros2":
        what = f"a ROS 2 bag's MCAP file (written by {library or 'an unnamed writer'})"
    else:
        what = f"an MCAP file of profile {profile!r} written by {json.dumps(library)}"
    return InputError(
        f"{path}: {what}, without explog metadata: not an explog log; pass a log written by "
        "explog run"
    )
