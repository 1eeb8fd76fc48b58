"""Logging budget for ``explog bench``: time added to a run, bytes per step of each file.

Budgets (issue 3, reset by issue 25): logging adds at most 5% to a run's wall time; the MCAP
log and the ``.rrd`` recording take at most 40 KB per decision step on average (env1), and at
most 48 KB for a run with predictions (PI_*). The reset is measured (env1, PI_m seed 0):
46.1 KB/step of MCAP, of which the lossless prediction (``/explog/prediction``: the float32
mean and variance of every predicted cell, bit for bit, which the PI_* recomputation reads)
is 29.1 KB by itself; 4.5 KB are indexes and summary; the display channels of issue 25 (the
``/scan`` LaserScan, the log-scale variance grid) added 1.9 KB over the 44.2 KB before. The
bench prints what each channel adds, so that a change names its cost.

The overhead is measured inside one run: the wall time spent in ``RunWriter`` (creation,
``write``, ``close``) against the rest of the loop, the rollout computing the records. Timing
the writer calls directly avoids comparing two separate runs whose noise is larger than the
effect. Importing rerun (a one-off per process, paid once per worker in a sweep) is timed
apart and not counted in the overhead.
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from time import perf_counter
from typing import Any

from explorer.records import Record, StepRecord
from recorder.background import BackgroundRunWriter
from recorder.sizes import ChannelSize, channel_sizes
from recorder.writer import RunWriter

OVERHEAD_BUDGET = 0.05
BYTES_PER_STEP_BUDGET = 40_000
PREDICTION_BYTES_PER_STEP_BUDGET = 48_000


@dataclass(frozen=True)
class LoggingBudget:
    """What one logged run cost."""

    steps: int
    run_s: float  # wall time of the loop without the writer
    logging_s: float  # wall time inside RunWriter: creation, write, close
    mcap_s: float  # of which in the MCAP sink's scan/step writes
    rrd_s: float  # of which in the Rerun sink's scan/step writes
    rerun_import_s: float  # one-off import of rerun in this process (0 if already imported)
    startup_s: float  # background writer: one-off start of the child process (imports, open)
    close_s: float  # of logging_s: the final close (background: waiting for the child to drain)
    background: bool  # True: writer in a child process (mcap_s/rrd_s are the child's times)
    mcap_bytes: int
    rrd_bytes: int
    channels: tuple[ChannelSize, ...] = ()  # what each MCAP channel adds
    predictions: bool = False  # the run logged predictions (PI_*): the larger budget

    @property
    def bytes_budget(self) -> int:
        return PREDICTION_BYTES_PER_STEP_BUDGET if self.predictions else BYTES_PER_STEP_BUDGET

    @property
    def overhead(self) -> float:
        """Logging time as a fraction of the run's own time."""
        return self.logging_s / self.run_s if self.run_s > 0 else float("inf")

    @property
    def mcap_bytes_per_step(self) -> float:
        return self.mcap_bytes / max(self.steps, 1)

    @property
    def rrd_bytes_per_step(self) -> float:
        return self.rrd_bytes / max(self.steps, 1)


def logging_budget(
    make_records: Callable[[], Iterable[Record]],
    *,
    background: bool = False,
) -> LoggingBudget:
    """Run ``make_records()`` once through a RunWriter (MCAP + .rrd) and measure the logging
    cost.

    ``make_records`` returns the records of one run (e.g. ``lambda: rollout(config)``); they
    are computed lazily inside the loop, so the loop's remaining time is the run itself. Files
    go to a temporary directory, deleted after. ``background`` measures
    :class:`~recorder.background.BackgroundRunWriter`: then the cost to the run is starting the
    child, pickling records onto its pipe and waiting for it at close.
    """
    rerun_import_s = 0.0
    if not background and "rerun" not in sys.modules:
        t0 = perf_counter()
        import recorder.rrd_writer  # noqa: F401  (imports rerun)

        rerun_import_s = perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="explog-bench-") as tmp:
        folder = Path(tmp)
        t_start = perf_counter()
        writer: RunWriter | BackgroundRunWriter
        if background:
            writer = BackgroundRunWriter(folder, name="bench", rrd=True, overwrite=True)
            writer.wait_ready()  # the child's start-up is a one-off, like the rerun import
            startup_s = perf_counter() - t_start
            t_start = perf_counter()
        else:
            writer = RunWriter(folder, name="bench", rrd=True, overwrite=True)
            startup_s = 0.0
        logging_s = perf_counter() - t_start
        steps = predictions = 0
        try:
            for record in make_records():
                t0 = perf_counter()
                writer.write(record)
                logging_s += perf_counter() - t0
                steps += isinstance(record, StepRecord)
                predictions += isinstance(record, StepRecord) and record.prediction is not None
        finally:
            t0 = perf_counter()
            writer.close()
            close_s = perf_counter() - t0
            logging_s += close_s
        total_s = perf_counter() - t_start
        assert writer.rrd_path is not None
        return LoggingBudget(
            steps=steps,
            run_s=total_s - logging_s,
            logging_s=logging_s,
            mcap_s=writer.mcap_s,
            rrd_s=writer.rrd_s,
            rerun_import_s=rerun_import_s,
            startup_s=startup_s,
            close_s=close_s,
            background=background,
            mcap_bytes=writer.mcap_path.stat().st_size,
            rrd_bytes=writer.rrd_path.stat().st_size,
            channels=tuple(channel_sizes(writer.mcap_path)),
            predictions=predictions > 0,
        )


@dataclass(frozen=True)
class SnapshotCost:
    """What the state snapshots (``/explog/snapshot``) add per decision step."""

    zstd_bytes_per_step: float  # the channel's share of the MCAP (explog.benchmarks channel sizes)
    raw_bytes_per_step: float
    capture_s: float  # per step: explorer.snapshot.capture (in the rollout)
    encode_s: float  # per step: codec.encode_snapshot + serialisation (in the MCAP sink)
    step_s: float  # per step: the run's own wall time, for the share


def snapshot_cost(b: LoggingBudget, config: Any, plan: Any, *, repeats: int = 200) -> SnapshotCost:
    """The snapshot channel's bytes in ``b``'s log and the wall time of one snapshot, timed
    ``repeats`` times on the run's environment with as many motion commands as the log's
    snapshots hold on average (capture and encoding are microseconds: one run's noise would
    hide them)."""
    from explorer.env import ExplorationEnv
    from explorer.snapshot import capture
    from recorder import codec, topics

    steps = max(b.steps, 1)
    row = next((c for c in b.channels if c.topic == topics.SNAPSHOT), None)
    env = ExplorationEnv(config, plan)
    rows = 64  # about a step's worth of World.advance calls
    capture_s = encode_s = 0.0
    for _ in range(repeats):
        env.world.motion[:] = [(0.3, 0.1, 0.0, 0.1)] * rows
        t0 = perf_counter()
        snap = capture(env, 1, first={}, decisions_after_99=0)
        t1 = perf_counter()
        codec.encode_snapshot(snap).SerializeToString(deterministic=True)
        encode_s += perf_counter() - t1
        capture_s += t1 - t0
    return SnapshotCost(
        zstd_bytes_per_step=(row.zstd_bytes if row else 0) / steps,
        raw_bytes_per_step=(row.raw_bytes if row else 0) / steps,
        capture_s=capture_s / repeats,
        encode_s=encode_s / repeats,
        step_s=b.run_s / steps,
    )


def format_snapshot_cost(c: SnapshotCost) -> str:
    total = c.capture_s + c.encode_s
    return (
        f"snapshots           {c.zstd_bytes_per_step / 1000:.2f} KB/step zstd "
        f"({c.raw_bytes_per_step / 1000:.2f} raw) on /explog/snapshot; "
        f"{1000 * total:.3f} ms/step wall (capture {1000 * c.capture_s:.3f}, encode "
        f"{1000 * c.encode_s:.3f}) = {100 * total / c.step_s:.2f}% of a step"
        if c.step_s > 0
        else "snapshots           no step"
    )


RUN_ID_FIELD_BYTES = 2 + 8
"""The run id in a step or status message: protobuf tag and length, then its 8 bytes."""


def format_logging_budget(b: LoggingBudget) -> str:
    """The ``explog bench`` block."""

    def verdict(ok: bool) -> str:
        return "ok" if ok else "OVER BUDGET"

    def pct(seconds: float) -> str:
        return f"{100 * seconds / b.run_s:.1f}%" if b.run_s > 0 else "n/a"

    budget = b.bytes_budget
    kb = budget / 1000
    lines = [
        f"decision steps      {b.steps}",
        f"run (no logging)    {b.run_s:.3f} s",
        f"writer              {'child process' if b.background else 'inline'}",
        f"logging             {b.logging_s:.3f} s = {pct(b.logging_s)} of the run "
        f"(budget {100 * OVERHEAD_BUDGET:.0f}%: {verdict(b.overhead <= OVERHEAD_BUDGET)})",
    ]
    if b.background:
        lines += [
            f"  child start       {b.startup_s:.3f} s (once per run, not counted)",
            f"  pickling + pipe   {b.logging_s - b.close_s:.3f} s = {pct(b.logging_s - b.close_s)}",
            f"  close (drain)     {b.close_s:.3f} s = {pct(b.close_s)}",
            f"  child MCAP work   {b.mcap_s:.3f} s, .rrd work {b.rrd_s:.3f} s (on the other core)",
        ]
    else:
        lines += [
            f"  MCAP writes       {b.mcap_s:.3f} s = {pct(b.mcap_s)}",
            f"  .rrd writes       {b.rrd_s:.3f} s = {pct(b.rrd_s)}",
            f"  open, close       {b.logging_s - b.mcap_s - b.rrd_s:.3f} s",
        ]
    lines += [
        f"rerun import        {b.rerun_import_s:.3f} s (once per process, not counted)",
        f"MCAP                {b.mcap_bytes_per_step / 1000:.1f} KB/step "
        f"(budget {kb:.0f}: {verdict(b.mcap_bytes_per_step <= budget)})",
        f"run id              {RUN_ID_FIELD_BYTES} bytes per step message and in the status "
        f"(before zstd), {100 * RUN_ID_FIELD_BYTES / max(b.mcap_bytes_per_step, 1):.2f}% of "
        "the MCAP per step",
    ]
    if b.channels:
        steps = max(b.steps, 1)
        packed = sum(c.zstd_bytes for c in b.channels)
        lines.append("  per channel        KB/step zstd (raw), messages")
        for c in b.channels:
            lines.append(
                f"    {c.topic:<22} {c.zstd_bytes / steps / 1000:6.2f} "
                f"({c.raw_bytes / steps / 1000:.2f}), {c.messages}"
            )
        lines.append(
            f"    {'indexes, summary':<22} {(b.mcap_bytes - packed) / steps / 1000:6.2f} "
            "(the rest of the file)"
        )
    lines.append(
        f".rrd                {b.rrd_bytes_per_step / 1000:.1f} KB/step "
        f"(budget {kb:.0f}: {verdict(b.rrd_bytes_per_step <= budget)})"
    )
    return "\n".join(lines)
