"""``RunWriter``: one run to ``NAME.mcap`` (+ ``NAME.rrd``), never half-written under a final name.

Usage (the composition root)::

    writer = RunWriter(out_dir, name="run", rrd=True)
    try:
        for record in rollout(...):
            writer.write(record)
    finally:
        writer.close()

While the run is in progress the files are ``NAME.mcap.partial`` and ``NAME.rrd.partial``.
``close()`` always writes a status record: the run's RunSummary if one was written, else an
``interrupted`` status built from the last step and scan seen; then fsyncs and renames both
files to their final names, atomically replacing an older run's (``overwrite``), which stays
whole until then. ``close(keep=False)`` (a run that failed) removes the ``.partial`` files
instead: nothing under a final name, the older run untouched (docs/method.md section 9.4). A
hard kill leaves the ``.partial`` files, which ``read_log`` still reads (every step up to the
last flush, ``truncated=True``).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from pathlib import Path
from time import perf_counter
from types import TracebackType
from typing import TYPE_CHECKING, Protocol

from explorer.errors import InputError
from explorer.records import (
    Pose2D,
    Record,
    RunStart,
    RunStatus,
    RunSummary,
    ScanRecord,
    StepRecord,
)
from recorder.mcap_writer import McapSink
from recorder.outputs import missing_folders, remove_empty  # re-exported: explog uses them

if TYPE_CHECKING:
    from recorder.rrd_writer import Live

PARTIAL = ".partial"
DISCARD = "discard"
"""What the parent sends a background writer's child instead of the end (None) when the run
failed: close and remove the partial files (:mod:`recorder.background`)."""


class Sink(Protocol):
    """What takes a run's records one kind at a time: the MCAP and Rerun sinks, RunWriter."""

    def start(self, start: RunStart) -> None: ...
    def scan(self, scan: ScanRecord) -> None: ...
    def step(self, step: StepRecord) -> None: ...
    def summary(self, summary: RunSummary) -> None: ...


def dispatch(sink: Sink, record: Record) -> None:
    """Hand ``record`` to the sink's method for its kind: the one dispatch on record types."""
    match record:
        case ScanRecord():  # the most frequent record first
            sink.scan(record)
        case StepRecord():
            sink.step(record)
        case RunStart():
            sink.start(record)
        case RunSummary():
            sink.summary(record)
        case _:
            raise TypeError(f"cannot write a {type(record).__name__}")


class RunWriter:
    """Writes the records of one run, in the order a rollout yields them.

    ``out_dir`` is created if needed. It must not already hold ``NAME.mcap`` or ``NAME.rrd``
    unless ``overwrite=True`` (then they are replaced when the new run closes, not before).
    ``flush_every_steps`` sets how many decision steps a hard kill may lose at most (see
    :mod:`recorder.mcap_writer`).
    ``live`` also streams the recording to a Rerun viewer (needs ``rrd=True``).
    """

    def __init__(
        self,
        out_dir: Path,
        name: str = "run",
        rrd: bool = True,
        *,
        overwrite: bool = False,
        flush_every_steps: int = 1,
        live: Live | None = None,
    ) -> None:
        self.mcap_path, self.rrd_path = prepare_output(out_dir, name, rrd, overwrite=overwrite)
        self._stale = stale_outputs(out_dir, name, rrd) if overwrite else []
        self._t0 = perf_counter()
        self.mcap_s = 0.0
        """Wall time spent in the MCAP sink's scan/step writes (for the logging budget)."""
        self.rrd_s = 0.0
        """Wall time spent in the Rerun sink's scan/step writes."""
        self._mcap = McapSink(_partial(self.mcap_path), flush_every_steps=flush_every_steps)
        self._rrd = None
        if self.rrd_path is not None:
            try:
                from recorder.rrd_writer import RrdSink  # rerun is heavy: import only when used

                self._rrd = RrdSink(_partial(self.rrd_path), live=live)
            except BaseException:
                self._mcap.close()
                _partial(self.mcap_path).unlink(missing_ok=True)
                raise
        self._started = False
        self._summary: RunSummary | None = None
        self._closed = False
        self._last_step = -1
        self._steps = 0
        self._sim_time_s = 0.0
        self._coverage = 0.0
        self._path_length_m = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._frontiers_left = (0, 0)  # (groups, cells) of the last step record

    def write(self, record: Record) -> None:
        """Write one record. RunStart must come first and RunSummary last."""
        dispatch(self, record)

    def _require_open(self) -> None:
        if self._closed or self._summary is not None:
            raise ValueError("RunWriter is closed" if self._closed else "record after RunSummary")

    def scan(self, scan: ScanRecord) -> None:
        self._require_open()
        self._require_start(scan)
        self._seen(scan.sim_time_s, scan.coverage, scan.pose)
        t0 = perf_counter()
        self._mcap.scan(scan)
        t1 = perf_counter()
        self.mcap_s += t1 - t0
        if self._rrd is not None:
            self._rrd.scan(scan)
            self.rrd_s += perf_counter() - t1

    def step(self, step: StepRecord) -> None:
        self._require_open()
        self._require_start(step)
        if step.step <= self._last_step:
            raise ValueError(f"step {step.step} follows step {self._last_step}")
        self._last_step = step.step
        self._steps += 1
        self._frontiers_left = (step.frontiers.count, int(step.frontiers.cells_ij.shape[0]))
        self._seen(step.sim_time_s, step.coverage, step.pose)
        t0 = perf_counter()
        self._mcap.step(step)
        t1 = perf_counter()
        self.mcap_s += t1 - t0
        if self._rrd is not None:
            self._rrd.step(step)
            self.rrd_s += perf_counter() - t1

    def start(self, start: RunStart) -> None:
        self._require_open()
        if self._started:
            raise ValueError("RunStart written twice")
        self._started = True
        self._mcap.start(start)
        if self._rrd is not None:
            self._rrd.start(start)

    def summary(self, summary: RunSummary) -> None:
        self._require_open()
        self._require_start(summary)
        self._summary = summary
        self._mcap.summary(summary)
        if self._rrd is not None:
            self._rrd.summary(summary)

    def _require_start(self, record: Record) -> None:
        if not self._started:
            raise ValueError(f"the first record must be RunStart, got {type(record).__name__}")

    def _seen(self, sim_time_s: float, coverage: float, pose: Pose2D) -> None:
        """Track what an ``interrupted`` status needs (the rollout's own summary never came)."""
        if sim_time_s > self._sim_time_s:
            self._sim_time_s = sim_time_s
        self._coverage = coverage
        last = self._last_xy
        if last is not None:
            self._path_length_m += math.hypot(pose.x_m - last[0], pose.y_m - last[1])
        self._last_xy = (pose.x_m, pose.y_m)

    def flush(self) -> None:
        """Hand everything written so far to the OS (the MCAP sink ends its chunk)."""
        if not self._closed:
            self._mcap.flush()

    @property
    def finished(self) -> bool:
        """True once a RunSummary was written."""
        return self._summary is not None

    def close(self, *, keep: bool = True) -> None:
        """Write an ``interrupted`` status if no RunSummary came, fsync, close and rename.

        Each file is renamed to its final name once its status record is written and it is
        closed; a file whose close failed keeps its ``.partial`` name (the first error is
        raised after both files were tried). If not even a RunStart was written there is no
        log worth keeping: the partial files are removed. ``keep=False`` (the run failed):
        the partial files are closed and removed, whatever was written; an older run under
        the final names stays. Idempotent.
        """
        if self._closed:
            return
        self._closed = True
        if not keep:
            self._discard()
            return
        errors: list[BaseException] = []

        def attempt(action: Callable[[], None]) -> bool:
            try:
                action()
            except BaseException as exc:  # re-raised below, once the other file was tried
                errors.append(exc)
                return False
            return True

        mcap_ok = rrd_ok = self._summary is not None
        if self._started and self._summary is None:
            interrupted = RunSummary(
                status=RunStatus.INTERRUPTED,
                exploration_time_s=float(self._sim_time_s),
                coverage=float(self._coverage),
                decision_steps=self._steps,
                path_length_m=self._path_length_m,  # from the poses seen, scan to scan
                wall_time_s=perf_counter() - self._t0,
                frontiers_left=self._frontiers_left[0],  # the last logged step's
                frontier_cells_left=self._frontiers_left[1],
            )
            self._summary = interrupted
            mcap_ok = attempt(lambda: self._mcap.summary(interrupted))
            rrd = self._rrd
            rrd_ok = rrd is None or attempt(lambda: rrd.summary(interrupted))
        mcap_ok = attempt(self._mcap.close) and mcap_ok
        if self._rrd is not None:
            rrd_ok = attempt(self._rrd.close) and rrd_ok
        for final, ok in ((self.mcap_path, mcap_ok), (self.rrd_path, rrd_ok)):
            if final is None:
                continue
            partial = _partial(final)
            if not self._started:
                partial.unlink(missing_ok=True)
            elif ok:
                partial.replace(final)
        if self._started and mcap_ok:
            for stale in self._stale:  # an older run's .rrd beside a new log without one
                stale.unlink(missing_ok=True)
        if errors:
            raise errors[0]

    def _discard(self) -> None:
        """Close both sinks and remove their partial files (errors of the close ignored: the
        run already failed with its own)."""
        for sink in (self._mcap, self._rrd):
            if sink is not None:
                with contextlib.suppress(Exception):  # the files go away anyway
                    sink.close()
        for final in (self.mcap_path, self.rrd_path):
            if final is not None:
                _partial(final).unlink(missing_ok=True)

    def adopt_name(self, mcap_path: Path, rrd_path: Path | None) -> None:
        """Take other final names: rename both ``.partial`` files now (atomically replacing
        what is there) and rename them to the new final names on close."""
        self._mcap.flush()
        for old, new in ((self.mcap_path, mcap_path), (self.rrd_path, rrd_path)):
            if old is not None and new is not None:
                _partial(old).replace(_partial(new))
        self.mcap_path, self.rrd_path = mcap_path, rrd_path

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


MAX_NAME_BYTES = 200
"""Longest run name: ``NAME.mcap.partial`` must fit the usual 255-byte file name limit."""


def prepare_output(
    out_dir: Path, name: str, rrd: bool, *, overwrite: bool
) -> tuple[Path, Path | None]:
    """Check and make the output folder; returns (NAME.mcap, NAME.rrd or None).

    A folder that already holds ``NAME.mcap`` or ``NAME.rrd`` holds a run: InputError unless
    ``overwrite``; nothing is removed here (the writer's close replaces them, and removes a
    stale ``.rrd`` a new log without one would leave beside it: :func:`stale_outputs`). A bad
    name, a file where the folder should be, or a folder that cannot be made or written to
    is an InputError too, raised before anything is created.
    """
    out_dir = Path(out_dir)
    if not name or "/" in name or name.startswith(".") or "\0" in name:
        raise InputError(f"run name {name!r} must be a plain file name")
    if len(name.encode()) > MAX_NAME_BYTES:
        raise InputError(
            f"run name is {len(name.encode())} bytes long; use at most {MAX_NAME_BYTES} "
            "(file names are limited to 255 bytes)"
        )
    for folder in (out_dir, *out_dir.parents):
        if folder.exists():
            if not folder.is_dir():
                raise InputError(f"output folder {out_dir}: {folder} is a file; choose a folder")
            break
    mcap_path = out_dir / f"{name}.mcap"
    existing = [p for p in (mcap_path, out_dir / f"{name}.rrd") if p.exists()]
    if existing and not overwrite:
        raise InputError(
            f"{existing[0]} already exists; choose another output directory or pass --overwrite"
        )
    created = missing_folders(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".{name}.probe"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        remove_empty(created)
        raise InputError(
            f"cannot write into the output folder {out_dir} ({exc.strerror or exc}); "
            "choose another folder"
        ) from None
    return mcap_path, (out_dir / f"{name}.rrd" if rrd else None)


def stale_outputs(out_dir: Path, name: str, rrd: bool) -> list[Path]:
    """What an overwriting run removes once its own log is in place: ``NAME.rrd`` when the
    new run writes none (it would describe the older run)."""
    return [] if rrd else [Path(out_dir) / f"{name}.rrd"]


def partial_path(path: Path) -> Path:
    """Where a file is written until it is complete: ``NAME.partial``."""
    return path.with_name(path.name + PARTIAL)


_partial = partial_path
