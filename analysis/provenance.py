"""How the machine reading a log differs from the one that wrote it.

Bit-for-bit agreement (recomputed metric values, re-simulated messages) holds for the same
CPU type and the same versions of the numerical libraries. A log records both in its
metadata; :func:`platform_differences` lists what differs here, so that a check can say so
and switch to its documented tolerance (or skip) instead of failing with no explanation.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

from recorder import LogData
from recorder.provenance import cpu_info, git_commit, package_versions

NUMERIC_PACKAGES = ("python", "numpy", "numba")
"""Packages whose version can change a metric value (the metric kernels run on them)."""
SIMULATION_PACKAGES = (*NUMERIC_PACKAGES, "pymunk")
"""... and, for a re-simulation, the physics engine too (torch is added for the network)."""


def recorded_facts(log: LogData) -> dict[str, Any]:
    """What the writer recorded about itself: the metadata record, and the provenance and
    inputs records where the log's format has them (they take precedence)."""
    out: dict[str, Any] = dict(log.metadata)
    for name in ("provenance", "inputs"):
        extra = getattr(log.start, name, None)
        if isinstance(extra, Mapping):
            out.update(extra)
    return out


def recorded_versions(log: LogData) -> dict[str, str]:
    """Package versions the writer recorded ({} if the log has none)."""
    versions: Any = recorded_facts(log).get("package_versions", {})
    if isinstance(versions, str):
        try:
            versions = json.loads(versions)
        except ValueError:
            return {}
    return {str(k): str(v) for k, v in versions.items()} if isinstance(versions, dict) else {}


def _cpu_model(text: str) -> str:
    # The logical CPU count does not change single-threaded numerics; the model can.
    return re.sub(r"\s*\(\d+ logical CPUs\)$", "", text).strip()


def platform_differences(log: LogData, packages: Sequence[str]) -> tuple[str, ...]:
    """One phrase per package (of ``packages``) or CPU that differs from the log's record."""
    recorded = recorded_versions(log)
    here = package_versions()
    out = []
    for name in packages:
        was, now = recorded.get(name, "unrecorded"), here.get(name, "absent")
        if was != now:
            out.append(f"{name} {was} in the log, {now} here")
    cpu_was, cpu_now = _cpu_model(str(recorded_facts(log).get("cpu", ""))), _cpu_model(cpu_info())
    if cpu_was != cpu_now:
        out.append(f"CPU {cpu_was or 'unrecorded'} in the log, {cpu_now} here")
    return tuple(out)


def code_difference(log: LogData) -> str | None:
    """A phrase if the log was written by another commit (or a modified tree) than this one."""
    was, now = str(recorded_facts(log).get("git_commit", "")), git_commit()
    if was and was == now and not was.endswith("-dirty"):
        return None
    return f"written by git {was or 'unknown'}, this tree is {now or 'unknown'}"


def recorded_weights_sha256(log: LogData) -> str | None:
    """sha256 of the prediction weights the run used, where the log records it."""
    value = recorded_facts(log).get("weights_sha256")
    return str(value) if value else None
