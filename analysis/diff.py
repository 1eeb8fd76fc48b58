"""Field-by-field difference of two logs' records, exact or within a tolerance.

The records of a log (scans, decision steps, the summary; in write order) are compared
pairwise. Floating-point fields and arrays agree when ``|a - b| <= atol + rtol * |b|`` (with
``rtol = atol = 0``: bit for bit, NaN equal to NaN); every discrete field (indices, counts,
flags, masks, status, metric names) must be equal. Wall-clock fields (step timings, the
run's wall time) are never compared. The first difference names the decision step, the
channel that carries the field and the field itself.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from explorer.records import RunSummary, ScanRecord, StepRecord
from recorder import LogData, topics

WALL_CLOCK_FIELDS = frozenset({"timings_s", "wall_time_s"})

_STEP_CHANNEL = {
    "log_odds": topics.MAP,
    "observed": topics.MAP,
    "pose": topics.POSE,
    "frontiers": topics.FRONTIERS,
    "viewpoints": topics.VIEWPOINTS,
    "path_xy_m": topics.PATH,
    "prediction": topics.PREDICTION,
}


@dataclass(frozen=True)
class RecordDifference:
    """Where two logs' records first differ."""

    step: int
    topic: str
    field: str  # dotted path, e.g. "viewpoints.values[I_m][4]"
    expected: str
    actual: str

    def describe(self) -> str:
        return (
            f"step {self.step}, channel {self.topic}: {self.field} is {self.actual}, "
            f"the log has {self.expected}"
        )


def _short(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"array{value.shape} {value.dtype}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _close(a: float, b: float, rtol: float, atol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b or abs(a - b) <= atol + rtol * abs(b)


def _array_diff(
    where: str, a: np.ndarray, b: np.ndarray, rtol: float, atol: float
) -> tuple[str, str, str] | None:
    if a.shape != b.shape or a.dtype != b.dtype:
        return where, _short(b), _short(a)
    if np.issubdtype(a.dtype, np.floating):
        same = np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True) | (a == b)
    else:
        same = a == b
    if bool(np.all(same)):
        return None
    k = np.unravel_index(int(np.argmin(same.reshape(-1))), a.shape)
    index = ", ".join(str(int(i)) for i in k)
    return f"{where}[{index}]", repr(b[k].item()), repr(a[k].item())


def field_difference(
    actual: Any, expected: Any, *, rtol: float = 0.0, atol: float = 0.0, where: str = ""
) -> tuple[str, str, str] | None:
    """(field path, expected, actual) of the first differing field, or None if they agree."""
    if dataclasses.is_dataclass(expected) and not isinstance(expected, type):
        if type(actual) is not type(expected):
            return where or "record", type(expected).__name__, type(actual).__name__
        for f in dataclasses.fields(expected):
            if f.name in WALL_CLOCK_FIELDS:
                continue
            sub = f"{where}.{f.name}" if where else f.name
            found = field_difference(
                getattr(actual, f.name), getattr(expected, f.name), rtol=rtol, atol=atol, where=sub
            )
            if found is not None:
                return found
        return None
    if expected is None or actual is None:
        return None if expected is actual else (where, _short(expected), _short(actual))
    if isinstance(expected, Mapping):
        if not isinstance(actual, Mapping) or list(actual) != list(expected):
            keys = list(actual) if isinstance(actual, Mapping) else actual
            return f"{where} (keys)", _short(list(expected)), _short(keys)
        for key in expected:
            found = field_difference(
                actual[key], expected[key], rtol=rtol, atol=atol, where=f"{where}[{key}]"
            )
            if found is not None:
                return found
        return None
    if isinstance(expected, np.ndarray):
        if not isinstance(actual, np.ndarray):
            return where, _short(expected), _short(actual)
        return _array_diff(where, actual, expected, rtol, atol)
    if isinstance(expected, float) and not isinstance(expected, bool):
        if isinstance(actual, int | float) and _close(float(actual), expected, rtol, atol):
            return None
        return where, repr(expected), repr(actual)
    return None if actual == expected else (where, _short(expected), _short(actual))


def _locate(record: Any, field: str) -> tuple[int, str]:
    if isinstance(record, StepRecord):
        head = field.split(".")[0].split("[")[0]
        return record.step, _STEP_CHANNEL.get(head, topics.STEP)
    if isinstance(record, ScanRecord):
        return record.step, topics.SCAN
    return -1, topics.STATUS


def first_record_difference(
    expected: LogData,
    actual: LogData,
    *,
    rtol: float = 0.0,
    atol: float = 0.0,
    prefix: bool = False,
) -> RecordDifference | None:
    """The first record of ``actual`` that differs from the reference log ``expected``.

    With ``prefix`` the reference was cut short (truncated or interrupted): its scans and
    steps must be the first records of ``actual`` and its status record is not compared.
    """
    want = [r for r in itertools.islice(expected.records(), 1, None)]
    have = [r for r in itertools.islice(actual.records(), 1, None)]
    if prefix:
        want = [r for r in want if not isinstance(r, RunSummary)]
    last_step = expected.steps[-1].step if expected.steps else 0
    for e, a in itertools.zip_longest(want, have):
        if e is None:
            if prefix:
                return None
            step, topic = _locate(a, "")
            return RecordDifference(step, topic, "record", "no more records", type(a).__name__)
        if a is None:
            step, topic = _locate(e, "")
            return RecordDifference(step, topic, "record", type(e).__name__, "no more records")
        found = field_difference(a, e, rtol=rtol, atol=atol)
        if found is not None:
            step, topic = _locate(e, found[0])
            if isinstance(e, RunSummary):
                step = last_step
            return RecordDifference(step, topic, *found)
    return None
