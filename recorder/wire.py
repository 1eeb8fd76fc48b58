"""Protobuf wire encoding of many small fixed-layout messages at once, with numpy.

Building hundreds of small protobuf messages one by one (every viewpoint arrow, every frontier
cell) costs microseconds each, which would be most of the logging time. A :class:`Layout`
describes a repeated message field whose fields are all doubles (or messages of doubles); it
is compiled once into a numpy row type and a template of the constant bytes (tags, lengths),
and :meth:`Layout.encode` fills the double columns of n rows in one assignment per column.
Every field is always written (zeros too), so all rows have one size. The bytes are valid wire
format: ``message.MergeFromString(bytes)`` appends the n entries to the repeated field
(test_recorder_display checks this against one-by-one construction).
"""

from __future__ import annotations

import math
import struct

import numpy as np

Spec = list[tuple[int, "str | Spec"]]
"""(field number, column name) for a double field, (field number, Spec) for a message field."""


def varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _flatten(spec: Spec) -> list[bytes | str]:
    """The message as pieces: constant bytes (tags, lengths) and double column names."""
    pieces: list[bytes | str] = []
    for number, value in spec:
        if isinstance(value, list):
            inner = _flatten(value)
            length = sum(len(p) if isinstance(p, bytes) else 8 for p in inner)
            pieces.append(bytes([number << 3 | 2]) + varint(length))
            pieces.extend(inner)
        else:
            pieces += [bytes([number << 3 | 1]), value]  # wire type 1: 64-bit
    return pieces


class Layout:
    """Encoder of n entries of the repeated message field ``field_number``."""

    def __init__(self, field_number: int, spec: Spec) -> None:
        pieces = _flatten(spec)
        length = sum(len(p) if isinstance(p, bytes) else 8 for p in pieces)
        pieces.insert(0, bytes([field_number << 3 | 2]) + varint(length))
        template = bytearray()
        names: list[str] = []
        offsets: list[int] = []
        for piece in pieces:
            if isinstance(piece, bytes):
                template += piece
            else:
                names.append(piece)
                offsets.append(len(template))
                template += bytes(8)
        if len(set(names)) != len(names):
            raise ValueError(f"column names must be unique, got {names}")
        self.columns = tuple(names)
        self._template = bytes(template)
        self._dtype = np.dtype(
            {
                "names": names,
                "formats": ["<f8"] * len(names),
                "offsets": offsets,
                "itemsize": len(template),
            }
        )

    def encode(self, n: int, **columns: np.ndarray | float) -> bytes:
        """Wire bytes of n entries; each column is an (n,) array or one value for all."""
        if set(columns) != set(self.columns):
            raise ValueError(f"columns {sorted(columns)} do not match {sorted(self.columns)}")
        if n == 0:
            return b""
        # A writable byte buffer viewed as rows: a structured copy would not keep the constant
        # bytes between the columns.
        buffer = bytearray(self._template * n)
        rows = np.frombuffer(buffer, dtype=self._dtype)
        for name, value in columns.items():
            rows[name] = value
        return bytes(buffer)


# Messages written at every scan, encoded with struct: a scan must cost microseconds.
_FRAME = struct.Struct("<BdBdBd")  # three double fields 1, 2, 3
_SCAN_TAIL = struct.Struct("<BdBBBdBdBdBd")  # sim_time_s, pose {x, y, yaw}, coverage
_QUAT = struct.Struct("<BdBdBdBd")


def scan_bytes(step: int, sim_time_s: float, x: float, y: float, yaw: float, cov: float) -> bytes:
    """``explog.Scan`` {step = 1, sim_time_s = 2, pose = 3 {x_m, y_m, yaw_rad}, coverage = 4}."""
    tail = _SCAN_TAIL.pack(0x11, sim_time_s, 0x1A, 27, 0x09, x, 0x11, y, 0x19, yaw, 0x21, cov)
    return b"\x08" + varint(step & 0xFFFF_FFFF_FFFF_FFFF) + tail


def pose_in_frame_bytes(ns: int, frame_id: str, x: float, y: float, yaw: float) -> bytes:
    """``foxglove.PoseInFrame`` {timestamp = 1, frame_id = 2, pose = 3}, position always set."""
    seconds, nanos = divmod(ns, 1_000_000_000)
    stamp = b"\x08" + varint(seconds) + b"\x10" + varint(nanos)
    frame = frame_id.encode()
    position = _FRAME.pack(0x09, x, 0x11, y, 0x19, 0.0)
    orientation = _QUAT.pack(0x09, 0.0, 0x11, 0.0, 0x19, math.sin(yaw / 2), 0x21, math.cos(yaw / 2))
    pose = b"\x0a\x1b" + position + b"\x12\x24" + orientation
    return (
        b"\x0a"
        + varint(len(stamp))
        + stamp
        + b"\x12"
        + varint(len(frame))
        + frame
        + b"\x1a"
        + varint(len(pose))
        + pose
    )


def frame_transform_bytes(
    ns: int, parent: str, child: str, x: float, y: float, yaw: float, z: float = 0.0
) -> bytes:
    """``foxglove.FrameTransform`` {timestamp = 1, parent_frame_id = 2, child_frame_id = 3,
    translation = 4, rotation = 5}: ``child`` at (x, y, z) in ``parent``, turned by ``yaw``."""
    seconds, nanos = divmod(ns, 1_000_000_000)
    stamp = b"\x08" + varint(seconds) + b"\x10" + varint(nanos)
    p, c = parent.encode(), child.encode()
    translation = _FRAME.pack(0x09, x, 0x11, y, 0x19, z)
    rotation = _QUAT.pack(0x09, 0.0, 0x11, 0.0, 0x19, math.sin(yaw / 2), 0x21, math.cos(yaw / 2))
    return (
        b"\x0a"
        + varint(len(stamp))
        + stamp
        + b"\x12"
        + varint(len(p))
        + p
        + b"\x1a"
        + varint(len(c))
        + c
        + b"\x22\x1b"
        + translation
        + b"\x2a\x24"
        + rotation
    )
