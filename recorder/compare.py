"""Message-by-message comparison of two explog MCAP logs (what ``explog reproduce`` checks).

Two runs of the same configuration and seed write the same messages, in the same order, on
every channel but :data:`recorder.topics.NONDETERMINISTIC` (wall-clock timing). This module
streams both files in write order and reports the first message that differs: its channel,
the decision step it belongs to (the MCAP ``sequence`` of every explog channel is the step
index) and what differs (log time, sequence, payload, or a message missing on one side).
"""

from __future__ import annotations

import itertools
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Message
from mcap.stream_reader import CRCValidationError, StreamReader

from explorer.errors import InputError
from recorder import topics

_CUT = (McapError, CRCValidationError, struct.error, zstandard.ZstdError, EOFError)


@dataclass(frozen=True)
class LogMessage:
    """One message as written: channel, simulated log time (ns), step index, payload."""

    topic: str
    log_time_ns: int
    step: int
    data: bytes


@dataclass(frozen=True)
class MessageDifference:
    """The first message where two logs part ways (``index`` counts compared messages)."""

    index: int
    topic: str
    step: int
    what: str  # "payload", "log time", "step", "channel", "missing", "extra"
    expected: LogMessage | None  # None: the reference log has no message here
    actual: LogMessage | None  # None: the new log stops before this message

    def describe(self) -> str:
        if self.what == "missing":
            return f"step {self.step}, channel {self.topic}: message missing from the new log"
        if self.what == "extra":
            return f"step {self.step}, channel {self.topic}: the new log has a message more"
        if self.what == "channel":
            assert self.actual is not None
            return (
                f"step {self.step}, channel {self.topic}: the new log has a {self.actual.topic} "
                "message here instead"
            )
        return f"step {self.step}, channel {self.topic}: {self.what} differs"


def log_messages(
    path: Path | str, *, skip: frozenset[str] = topics.NONDETERMINISTIC
) -> Iterator[LogMessage]:
    """Every message of a log in write order, but those on ``skip`` channels.

    A truncated log yields its messages up to the last complete chunk, like ``read_log``.
    """
    path = Path(path)
    channels: dict[int, str] = {}
    with open(path, "rb") as f:
        records = StreamReader(f, validate_crcs=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except _CUT:
                if not channels:
                    raise InputError(f"{path}: not a readable MCAP log") from None
                return
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                topic = channels.get(record.channel_id, "")
                if topic in skip:
                    continue
                yield LogMessage(topic, record.log_time, record.sequence, bytes(record.data))


def _what(expected: LogMessage, actual: LogMessage) -> str | None:
    if expected.topic != actual.topic:
        return "channel"
    if expected.step != actual.step:
        return "step"
    if expected.log_time_ns != actual.log_time_ns:
        return "log time"
    if expected.data != actual.data:
        return "payload"
    return None


def first_difference(
    expected: Path | str,
    actual: Path | str,
    *,
    prefix: bool = False,
    skip: frozenset[str] = topics.NONDETERMINISTIC,
) -> tuple[MessageDifference | None, int]:
    """The first differing message of ``actual`` against the reference ``expected``, if any,
    and the number of messages compared.

    With ``prefix`` the reference may end first (it was cut short: truncated or interrupted);
    the messages it has must then be the first messages of ``actual``.
    """
    count = 0
    pairs = itertools.zip_longest(
        log_messages(expected, skip=skip), log_messages(actual, skip=skip)
    )
    for index, (e, a) in enumerate(pairs):
        if e is None:
            if prefix:
                return None, count
            assert a is not None
            return MessageDifference(index, a.topic, a.step, "extra", None, a), count
        if a is None:
            return MessageDifference(index, e.topic, e.step, "missing", e, None), count
        what = _what(e, a)
        if what is not None:
            return MessageDifference(index, e.topic, e.step, what, e, a), count
        count += 1
    return None, count
