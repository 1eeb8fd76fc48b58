"""Regression assertions on stored explog logs, for users' own test suites.

::

    from explog.testing import assert_recomputes

    def test_my_logs(explog_log):  # the pytest plugin runs this once per log
        assert_recomputes(explog_log)

Run with ``pytest --explog-logs runs/`` (folders are searched for ``*.mcap``), or set
``explog_logs`` in the ini file, or mark a test ``@pytest.mark.explog_logs("runs/")``.

- :func:`assert_recomputes` recomputes every logged metric value from the log alone (what
  ``explog verify`` does) and fails naming the first step, metric and viewpoint that differ.
- :func:`assert_reproduces` re-simulates the run from the configuration, plan and weights
  embedded in the log and compares every message but timing (what ``explog reproduce``
  does), failing with the first differing step and channel.

Bit-for-bit agreement holds on the platform that wrote the log. Where the CPU model or a
numerical library's version differs from the log's record, the assertion says so in its
message and compares with a documented tolerance (``analysis.recompute.RECOMPUTE_TOLERANCE``
for recomputed values; ``explog.reproduce.RTOL`` / ``ATOL`` for re-simulated records), or,
with ``on_platform_difference="skip"``, skips the test with that reason.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from recorder import LogData

PlatformPolicy = Literal["tolerance", "skip", "exact"]


def _skip(reason: str) -> None:
    import pytest

    pytest.skip(reason)


def assert_recomputes(
    log: Path | str | LogData,
    *,
    tolerance: float | None = None,
    on_platform_difference: PlatformPolicy = "tolerance",
    allow_partial: bool = False,
) -> None:
    """Every logged metric value of ``log`` recomputes from the log alone.

    ``tolerance=None``: bit for bit on the log's platform; elsewhere ``RECOMPUTE_TOLERANCE``
    (``on_platform_difference="tolerance"``), a skip (``"skip"``) or still bit for bit
    (``"exact"``). A truncated log, or one without steps, fails unless ``allow_partial``.
    """
    __tracebackhide__ = True
    from analysis.provenance import NUMERIC_PACKAGES, platform_differences
    from analysis.recompute import verify_log
    from recorder import read_log

    data = log if isinstance(log, LogData) else read_log(log)
    platform = platform_differences(data, NUMERIC_PACKAGES)
    if tolerance is None and platform:
        if on_platform_difference == "skip":
            _skip(f"{data.path}: platform differs from the log's: {'; '.join(platform)}")
        if on_platform_difference == "exact":
            tolerance = 0.0
    result = verify_log(data, tolerance=tolerance)
    message = result.describe()
    if platform:
        message += " [platform differs from the log's: " + "; ".join(platform) + "]"
    if result.failure is not None:
        raise AssertionError(message)
    if not result.complete and not allow_partial:
        raise AssertionError(message)


def assert_reproduces(
    log: Path | str,
    *,
    on_platform_difference: PlatformPolicy = "tolerance",
    weights: Path | None = None,
    allow_partial: bool = False,
) -> None:
    """Re-simulating ``log`` gives the same messages on every channel but timing.

    On the log's platform the comparison is bit for bit; elsewhere it is field by field
    within ``explog.reproduce.RTOL`` / ``ATOL`` (``NETWORK_RTOL`` / ``NETWORK_ATOL`` for a run
    that used the network; ``"tolerance"``), skipped (``"skip"``) or
    still bit for bit (``"exact"``). A log of an unfinished run (truncated or interrupted)
    is compared as a prefix and fails unless ``allow_partial``.
    """
    __tracebackhide__ = True
    from analysis.provenance import SIMULATION_PACKAGES, platform_differences
    from explog.reproduce import Mode, reproduce_log
    from explorer.registry import prediction_metrics
    from recorder import read_log

    if on_platform_difference == "skip":
        data = read_log(log)
        packages = list(SIMULATION_PACKAGES)
        if any(m in prediction_metrics() for m in data.start.metrics):
            packages.append("torch")
        platform = platform_differences(data, packages)
        if platform:
            _skip(f"{data.path}: platform differs from the log's: {'; '.join(platform)}")
    mode: Mode = "exact" if on_platform_difference == "exact" else "auto"
    result = reproduce_log(log, mode=mode, weights=weights)
    if result.difference is not None or (not result.complete and not allow_partial):
        raise AssertionError(result.describe())
