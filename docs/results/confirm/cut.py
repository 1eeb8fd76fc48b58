"""The confirmatory study's reading of the frontier-size stopping rule off logs written without
it (docs/method.md 4.6): a run with ``planner.stop_frontier_m = L`` is the run without it cut
before the first decision whose logged frontiers total less than L metres (and are not none).

Used by ``pilot.py`` (which checks the equivalence on real logs, message by message) and by
``analyse.py`` (which reads the study's stop-rule arm from the no-frontier-left runs).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from explorer.config import RunConfig
from explorer.rollout import frontier_size_stop
from recorder import topics
from recorder.compare import LogMessage, log_messages
from recorder.schema import Step, message_class


@dataclass(frozen=True)
class Cut:
    """Where the rule ends a run: decision ``step`` (not written by a run with the rule), at
    ``time_s`` simulated seconds and ``coverage``; ``fired`` False when it never fires (the run
    is then unchanged, ending as it did)."""

    fired: bool
    step: int
    time_s: float
    coverage: float
    frontier_m: float


def cut_of(log: Any, threshold_m: float) -> Cut:
    """The rule's ending of ``log`` (a :class:`recorder.LogData` of a finished or capped run):
    the library's own rule (:func:`explorer.rollout.frontier_size_stop`) applied to each logged
    decision under the logged configuration with ``planner.stop_frontier_m = threshold_m``."""
    base = RunConfig.from_dict(dict(log.start.config))
    config = replace(base, planner=replace(base.planner, stop_frontier_m=threshold_m))
    for s in log.steps:
        length = frontier_size_stop(s.frontiers, config)
        if length is not None:
            return Cut(True, s.step, s.sim_time_s, s.coverage, length)
    summary = log.summary
    return Cut(
        False,
        len(log.steps),
        summary.exploration_time_s,
        summary.coverage,
        math.nan,
    )


def _normalised(m: LogMessage) -> bytes:
    """A message's bytes without the run id that steps and snapshots carry (the
    configuration, hence the id, differs)."""
    data = m.data
    if m.topic in (topics.STEP, topics.SNAPSHOT):
        msg = Step() if m.topic == topics.STEP else message_class("Snapshot")()
        msg.ParseFromString(data)
        msg.ClearField("run_id")
        data = msg.SerializeToString(deterministic=True)
    head = f"{m.topic}\0{m.step}\0{m.log_time_ns}\0".encode()
    return head + data


def _body(path: Path) -> Iterator[LogMessage]:
    """Every message but the status (the summary differs by design) and the wall-clock timing
    channel (not deterministic)."""
    skip = {topics.STATUS, *topics.NONDETERMINISTIC}
    return (m for m in log_messages(path) if m.topic not in skip)


def digests(with_rule: Path, without_rule: Path) -> tuple[str, str, int, LogMessage | None]:
    """sha256 of the run with the rule (every message but the status and timing) and of the
    run without it cut to as many messages, the count, and the first message after the cut
    (None if the log ends there)."""
    a, b = hashlib.sha256(), hashlib.sha256()
    n = 0
    for m in _body(with_rule):
        a.update(_normalised(m))
        n += 1
    rest = _body(without_rule)
    for _ in range(n):
        m = next(rest, None)
        if m is None:
            break
        b.update(_normalised(m))
    return a.hexdigest(), b.hexdigest(), n, next(rest, None)
