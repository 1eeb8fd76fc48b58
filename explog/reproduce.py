"""Re-simulate a run from its log alone and compare every message but timing.

The log holds everything the run depended on: the resolved configuration, the floor plan's
text and (for a run that used the network) the weights file's path, with its sha256 where the
log records one. :func:`reproduce_log` runs the rollout again from those, writes the records
with the same writer to a temporary log, and compares the two logs:

- **exact** (the default when this machine's CPU model and the versions of python, numpy,
  numba, pymunk and, for a run that used the network, torch are those the log records): every
  message on every channel but ``/explog/timing`` must be byte-identical; the first one that
  is not is named by decision step and channel, and the differing record field is named too.
  A log of another record schema version (written by an explog that encoded its messages
  differently) is compared record by record instead, still bit for bit, and the result says so;
- **tolerance** (the default when any of those differ, which the result states): the
  records are compared field by field, floating-point values within
  ``|a - b| <= atol + rtol * |b|`` (:data:`RTOL`, :data:`ATOL`; :data:`NETWORK_RTOL`,
  :data:`NETWORK_ATOL` for a run that used the network) and every discrete value
  (indices, counts, masks, status) exactly. A decision that flips is still a difference.

A log that holds only part of a run (truncated, or interrupted by a signal) is compared as a
prefix: its steps must be the first steps of the re-simulation. The result is then
``partial``, never ``ok``.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from analysis.diff import first_record_difference
from analysis.provenance import (
    SIMULATION_PACKAGES,
    code_difference,
    platform_differences,
    recorded_weights_sha256,
)
from explorer.config import RunConfig
from explorer.errors import InputError
from explorer.records import RECORD_SCHEMA_VERSION, RunStatus, StepRecord
from explorer.registry import prediction_metrics
from recorder import LogData, read_log, topics

RTOL = 1e-6
"""Relative tolerance of a re-simulation on another platform (float fields)."""
ATOL = 1e-9
"""Absolute tolerance of a re-simulation on another platform (float fields)."""
NETWORK_RTOL = 1e-4
"""Relative tolerance on another platform for a run that used the network. Its float32
convolutions run other oneDNN kernels on another CPU and round differently (measured: a
prediction variance of 0.00791630 on an Intel Xeon is 0.00791630 - 1.0e-8, 1.3e-6 relative, on an
AMD EPYC), and every value computed from the predictions (the PI_* metrics) inherits that."""
NETWORK_ATOL = 1e-7
"""Absolute tolerance on another platform for a run that used the network (see NETWORK_RTOL)."""

Mode = Literal["auto", "exact", "tolerance"]


@dataclass(frozen=True)
class Reproduction:
    """What re-simulating one log showed."""

    log: Path
    mode: Literal["exact", "tolerance"]
    compared: Literal["messages", "records"]  # bytes of every message, or decoded records
    complete: bool  # the log holds a whole run (not truncated, not interrupted)
    steps_logged: int
    steps_matched: int  # steps of the log reproduced before the first difference
    difference: str | None  # the first difference, by step, channel and field
    platform: tuple[str, ...]  # how this machine differs from the one that wrote the log
    notes: tuple[str, ...]  # weights not verifiable, another code version, ...
    rtol: float = 0.0  # the tolerances of a "tolerance" comparison
    atol: float = 0.0

    @property
    def ok(self) -> bool:
        return self.difference is None and self.complete

    @property
    def exit_code(self) -> int:
        """0 reproduced, 1 a difference or a log that could be checked only in part."""
        return 0 if self.ok else 1

    def describe(self) -> str:
        how = (
            "bit for bit"
            if self.mode == "exact"
            else f"within rtol {self.rtol:g}, atol {self.atol:g}"
        )
        lines = []
        if self.difference is not None:
            lines.append(f"{self.log}: not reproduced ({how}): {self.difference}")
        elif not self.complete:
            lines.append(
                f"{self.log}: checked only in part: the log holds {self.steps_logged} steps of "
                f"an unfinished run; all {self.steps_matched} reproduced ({how})"
            )
        else:
            what = (
                "every message but timing"
                if self.compared == "messages"
                else "every record but wall-clock timings"
            )
            lines.append(f"{self.log}: reproduced, {self.steps_logged} steps, {what} ({how})")
        if self.platform:
            lines.append("  platform differs from the log's: " + "; ".join(self.platform))
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def log_is_complete(log: LogData) -> bool:
    """True if the log holds a whole run: its footer, its status, and not interrupted."""
    return (
        not log.truncated
        and log.summary is not None
        and log.summary.status != RunStatus.INTERRUPTED
    )


def as_stored(log: LogData) -> LogData:
    """The log with its predictions reduced to the cells the current format stores (the
    others NaN, as a log of this format reads back) and without the scan beams (record
    schema 1.2 on): records of logs written in another record schema then compare with a new
    log's on what both hold. ``coverage_observable`` of the status record (record schema 2.2
    on) is left out for the same reason: an older log cannot hold it."""
    from recorder.codec import kept_cells

    steps = []
    for st in log.steps:
        p = st.prediction
        if p is not None and p.mean.size:
            kept = kept_cells(p.offsets_ij, p.mean.shape[1], st.observed)
            nan = np.float32(np.nan)
            p = replace(
                p, mean=np.where(kept, p.mean, nan), variance=np.where(kept, p.variance, nan)
            )
            st = replace(st, prediction=p)
        steps.append(replace(st, scan_ranges_m=None))
    summary = log.summary
    if summary is not None:
        summary = replace(summary, coverage_observable=None)
    return replace(log, steps=steps, summary=summary)


def resimulate(
    log: LogData, out_dir: Path, *, weights: Path | None = None
) -> tuple[Path, list[str]]:
    """Run the log's configuration on its embedded plan again; returns the new log's path.

    A log of an unfinished run is re-simulated one step past its last step, no further.
    """
    from explog.branch import logged_branch, with_weights
    from explog.service import load_predictor, resolve_weights
    from explorer.rollout import rollout
    from explorer.world.floorplan import parse_plan
    from recorder import RunWriter

    try:
        config = RunConfig.from_dict(dict(log.start.config))
    except (InputError, TypeError) as exc:
        raise InputError(f"{log.path}: the logged configuration does not load ({exc})") from None
    plan = parse_plan(log.start.plan_json, source=f"{log.path} (embedded plan)")
    notes: list[str] = []
    branch = logged_branch(log)
    parent = config if branch is None else branch.parent
    if branch is not None:
        notes.append(
            f"branched log: re-simulated as its parent ({parent.method}) up to decision "
            f"{branch.at_step}, then the branch ({branch.mode}, {branch.config.method}"
            + (f", replicate {branch.replicate}" if branch.replicate is not None else "")
            + "), as explog branch ran it"
            + (
                f"; its parent is itself a branch ({branch.levels()} levels), followed likewise"
                if branch.base is not None
                else ""
            )
        )
    predictor = None
    used = branch.configs() if branch is not None else (config,)
    if any(c.uses_prediction for c in used):
        config = resolve_weights(config, weights)
        path = Path(config.prediction.weights_path)
        recorded = recorded_weights_sha256(log)
        if branch is not None:
            branch = with_weights(branch, str(path))
            parent = branch.parent
        # The predictor hashes the bytes it is built from: the file is read and hashed once.
        network = next(c for c in (config, *used) if c.uses_prediction)
        predictor = load_predictor(network, weights=path)
        assert predictor is not None
        found = predictor.weights_sha256
        if recorded is None:
            notes.append(
                f"the log records no weights sha256; used {path} (sha256 {found[:12]}), unverified"
            )
        elif recorded != found:
            raise InputError(
                f"{path} has sha256 {found[:12]}, the log's run used {recorded[:12]}; "
                "pass --weights with the file the run used"
            )
    limit = None if log_is_complete(log) else len(log.steps)
    seen = 0

    def stop() -> bool:
        return limit is not None and seen > limit

    # Snapshots exactly where the log has them: the same messages on every channel.
    snapshots = bool(log.steps) and log.steps[0].snapshot is not None
    with RunWriter(out_dir, name="reproduced", rrd=False, overwrite=True) as writer:
        for record in rollout(
            parent,
            plan=plan,
            predictor=predictor,
            should_stop=stop,
            snapshots=snapshots,
            branch=branch,
        ):
            writer.write(record)
            if isinstance(record, StepRecord):
                seen += 1
    return writer.mcap_path, notes


def reproduce_log(
    path: Path | str,
    *,
    mode: Mode = "auto",
    weights: Path | None = None,
    work_dir: Path | None = None,
) -> Reproduction:
    """Re-simulate the run of the log at ``path`` and compare (see the module docstring).

    ``mode="auto"`` is exact on the log's platform and tolerant elsewhere. Raises
    InputError for an unreadable log or missing / mismatched weights.
    """
    from recorder.compare import first_difference

    log = read_log(path)
    packages = list(SIMULATION_PACKAGES)
    network = any(m in prediction_metrics() for m in log.start.metrics)
    if network:
        packages.append("torch")
    platform = platform_differences(log, packages)
    chosen: Literal["exact", "tolerance"]
    if mode == "auto":
        chosen = "tolerance" if platform else "exact"
    else:
        chosen = mode
    complete = log_is_complete(log)
    rtol, atol = (0.0, 0.0)
    if chosen == "tolerance":
        rtol, atol = (NETWORK_RTOL, NETWORK_ATOL) if network else (RTOL, ATOL)
    with tempfile.TemporaryDirectory(prefix="explog-reproduce-", dir=work_dir) as tmp:
        new_path, notes = resimulate(log, Path(tmp), weights=weights)
        code = code_difference(log)
        if code is not None:
            notes.append(code)
        new = read_log(new_path)
        difference: str | None = None
        same_format = log.start.record_schema_version == RECORD_SCHEMA_VERSION
        if not same_format:
            notes.append(
                f"the log has record schema {log.start.record_schema_version}, this explog "
                f"writes {RECORD_SCHEMA_VERSION}: messages are encoded differently, so the "
                "records are compared field by field (predictions at the cells this format "
                "stores)"
            )
            log, new = as_stored(log), as_stored(new)
        if chosen == "exact" and same_format:
            skip = topics.NONDETERMINISTIC | (set() if complete else {topics.STATUS})
            found, _count = first_difference(
                log.path, new_path, prefix=not complete, skip=frozenset(skip)
            )
            steps_matched = len(log.steps)
            if found is not None:
                difference = found.describe()
                field = first_record_difference(log, new, prefix=not complete)
                if field is not None:
                    difference += f" ({field.field}: the log has {field.expected}, "
                    difference += f"the re-simulation {field.actual})"
                steps_matched = found.step
        else:
            field = first_record_difference(log, new, rtol=rtol, atol=atol, prefix=not complete)
            difference = field.describe() if field is not None else None
            steps_matched = field.step if field is not None else len(log.steps)
    return Reproduction(
        log=Path(path),
        mode=chosen,
        compared="messages" if chosen == "exact" and same_format else "records",
        complete=complete,
        steps_logged=len(log.steps),
        steps_matched=max(0, min(steps_matched, len(log.steps))),
        difference=difference,
        platform=platform,
        notes=tuple(notes),
        rtol=rtol,
        atol=atol,
    )
