"""A strict MCAP record scanner that checks every CRC a file has and tells cut from damaged.

mcap's own StreamReader skips attachment CRCs, never checks the footer's summary CRC, skips
unknown opcodes, and raises the same errors for a file cut short (a killed writer) and for a
damaged one. explog's reader needs the difference: a log cut at its end is a truncated run
(every whole record before the cut is good), anything else is corruption and is refused.

Rules, for a file of N bytes:

- it starts with the MCAP magic; every record is ``opcode (u8), length (u64), body``;
- a record whose header or body runs past byte N is the cut: ``truncated`` (no error);
- an opcode explog never writes (unknown, 0) or a body that does not parse to exactly its
  length is corruption;
- chunk (uncompressed CRC, size), attachment (CRC) and footer (summary CRC) must be present
  and match; the data end's data section CRC must match when present (the reader requires
  it of explog logs, whose writer always computes it);
- after the footer comes the closing magic and nothing else.

``require_crcs=False`` (ROS 2 bags, which other writers write without CRCs) accepts a chunk,
attachment or footer whose CRC is 0 ("not computed" in MCAP) and counts them in
:attr:`ScanState.unchecked`; a CRC that is there must still match.

Any violation raises :class:`CorruptLog` with the byte offset.
"""

from __future__ import annotations

import io
import mmap
import struct
import zlib
from collections.abc import Generator, Iterator
from dataclasses import dataclass

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
_FOOTER_FIELDS = struct.Struct("<QQ")
_MAX_CHUNK_BYTES = 1 << 30  # an uncompressed size above this is a damaged field, not a chunk

_TYPES: dict[int, type[McapRecord]] = {
    Opcode.HEADER: Header,
    Opcode.FOOTER: Footer,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.MESSAGE: Message,
    Opcode.CHUNK: Chunk,
    Opcode.MESSAGE_INDEX: MessageIndex,
    Opcode.CHUNK_INDEX: ChunkIndex,
    Opcode.ATTACHMENT: Attachment,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex,
    Opcode.STATISTICS: Statistics,
    Opcode.METADATA: Metadata,
    Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.SUMMARY_OFFSET: SummaryOffset,
    Opcode.DATA_END: DataEnd,
}
_IN_CHUNK = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE)


class CorruptLog(ValueError):
    """The file is damaged (not merely cut short); ``offset`` is where it was found."""

    def __init__(self, offset: int, why: str) -> None:
        super().__init__(f"damaged at byte {offset}: {why}")
        self.offset = offset


class NotMcap(ValueError):
    """The file does not start with the MCAP magic bytes."""


@dataclass
class ScanState:
    """Filled in while :func:`scan` runs; read it once the iterator is exhausted."""

    truncated: bool = True
    """No footer with its closing magic was reached (the writer was killed)."""
    cut_at: int = -1
    """Offset of the incomplete record at the end of a truncated file (-1: none)."""
    data_end_seen: bool = False
    """The data section is complete."""
    data_crc_checked: bool = False
    """Its data end record had a CRC (0 means "not computed" in MCAP), and it matched."""
    checked: int = 0
    """Chunks, attachments and footers whose CRC was there and matched."""
    unchecked: int = 0
    """Chunks, attachments and footers without a CRC (only with ``require_crcs=False``)."""


def _parse(opcode: int, body: bytes, offset: int) -> McapRecord:
    kind = _TYPES.get(opcode)
    if kind is None:
        raise CorruptLog(offset, f"unknown record opcode 0x{opcode:02x}")
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if kind is Message:
            record: McapRecord = Message.read(stream, len(body))
        else:
            record = kind.read(stream)  # type: ignore[attr-defined]
    except (McapError, struct.error, UnicodeDecodeError, ValueError, EOFError) as exc:
        raise CorruptLog(offset, f"{kind.__name__} record does not parse ({exc})") from None
    if stream.count != len(body):
        raise CorruptLog(
            offset, f"{kind.__name__} record is {len(body)} bytes, its fields {stream.count}"
        )
    return record


def _crc_ok(recorded: int, actual: int, state: ScanState, require: bool) -> bool:
    """Whether a record's CRC passes: it matches, or it is 0 and CRCs are not required."""
    if recorded == 0 and not require:
        state.unchecked += 1
        return True
    state.checked += 1
    return recorded != 0 and recorded == actual


def _chunk_records(
    chunk: Chunk, offset: int, state: ScanState, require: bool
) -> Iterator[McapRecord]:
    if chunk.compression not in ("zstd", ""):
        raise CorruptLog(offset, f"chunk compression {chunk.compression!r}")
    if chunk.uncompressed_size > _MAX_CHUNK_BYTES:
        raise CorruptLog(offset, f"chunk claims {chunk.uncompressed_size} uncompressed bytes")
    data = chunk.data
    if chunk.compression == "zstd":
        try:
            data = zstandard.ZstdDecompressor().decompress(
                data, max_output_size=chunk.uncompressed_size
            )
        except zstandard.ZstdError as exc:
            raise CorruptLog(offset, f"chunk does not decompress ({exc})") from None
    if len(data) != chunk.uncompressed_size:
        raise CorruptLog(offset, "chunk size differs from its uncompressed_size")
    if not _crc_ok(chunk.uncompressed_crc, zlib.crc32(data), state, require):
        raise CorruptLog(offset, "chunk CRC mismatch")
    pos = 0
    while pos < len(data):
        if pos + 9 > len(data):
            raise CorruptLog(offset, "chunk ends inside a record header")
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        if opcode not in _IN_CHUNK or pos + 9 + length > len(data):
            raise CorruptLog(offset, "chunk holds a malformed record")
        yield _parse(opcode, bytes(data[pos + 9 : pos + 9 + length]), offset)
        pos += 9 + length


def scan(
    data: bytes | mmap.mmap, state: ScanState, *, require_crcs: bool = True
) -> Generator[McapRecord, None, None]:
    """Every record of the file, chunks opened, in file order; see the module's rules."""
    if data[: len(MAGIC)] != MAGIC:
        raise NotMcap("bad magic bytes" if len(data) >= len(MAGIC) else "too short")
    pos = len(MAGIC)
    n = len(data)
    view = memoryview(data)
    # A file that ends with a footer record and the magic was written to its end: nothing in
    # it may look cut (a damaged length field would otherwise pass for a killed writer).
    # The closing magic alone decides it (not the footer's opcode and length, which a flipped
    # byte changes): a killed writer never wrote it, and a cut that happens to end in those
    # 8 bytes is vanishingly rare.
    whole = n >= 2 * len(MAGIC) + 9 + 20 and data[n - len(MAGIC) :] == MAGIC
    while True:
        if pos == n or pos + 9 > n:
            if whole:
                raise CorruptLog(pos, "a record runs past the footer")
            state.cut_at = -1 if pos == n else pos
            return  # truncated (at a record boundary, or inside a record header)
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        if opcode not in _TYPES:
            raise CorruptLog(pos, f"unknown record opcode 0x{opcode:02x}")
        end = pos + 9 + length
        if end > n:
            if whole or length > _MAX_CHUNK_BYTES:
                raise CorruptLog(pos, f"record length {length} runs past the end of the file")
            state.cut_at = pos
            return
        body = bytes(view[pos + 9 : end])
        record = _parse(opcode, body, pos)
        if isinstance(record, Chunk):
            yield from _chunk_records(record, pos, state, require_crcs)
        elif isinstance(record, Attachment):
            (crc,) = struct.unpack_from("<I", body, len(body) - 4)
            if not _crc_ok(crc, zlib.crc32(body[:-4]), state, require_crcs):
                raise CorruptLog(pos, f"attachment {record.name!r} CRC mismatch")
            yield record
        elif isinstance(record, DataEnd):
            if record.data_section_crc != 0:
                if record.data_section_crc != zlib.crc32(view[:pos]):
                    raise CorruptLog(pos, "data section CRC mismatch")
                state.data_crc_checked = True
            state.data_end_seen = True
            yield record
        elif isinstance(record, Footer):
            _check_footer(data, record, pos, state, require_crcs)
            if data[end:] != MAGIC:
                why = "bytes after the closing magic" if n > end + 8 else "no closing magic"
                raise CorruptLog(end, why)
            state.truncated = False
            yield record
            return
        else:
            yield record
        pos = end


def _check_footer(
    data: bytes | mmap.mmap, footer: Footer, pos: int, state: ScanState, require: bool
) -> None:
    start = footer.summary_start or pos
    if start > pos or (not footer.summary_crc and require):
        raise CorruptLog(pos, "footer without a valid summary CRC")
    fields = _RECORD_HEADER.pack(Opcode.FOOTER, 20) + _FOOTER_FIELDS.pack(
        footer.summary_start, footer.summary_offset_start
    )
    if not _crc_ok(footer.summary_crc, zlib.crc32(data[start:pos] + fields), state, require):
        raise CorruptLog(pos, "summary CRC mismatch")
