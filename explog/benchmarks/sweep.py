"""``explog bench --only sweep``: how a sweep's throughput scales with workers, pool and Ray.

One small sweep (env1, I_n and I_v, 4 seeds, capped at 90 s simulated) is run from scratch
with 1 and 2 workers on the local process pool and on a local Ray instance. Throughput is runs
per wall-clock second from the first submission to the last marker, worker start-up included
(every process loads the compiled kernels once). Ray's fixed cost, starting the local instance,
is timed on its own and left out of its throughput.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from explorer.paths import ENVIRONMENTS, shipped

BENCH_ENV = f"{ENVIRONMENTS}/env1.json"
METHODS = ("I_n", "I_v")
SEEDS = (0, 1, 2, 3)
TIME_CAP_S = "90"


@dataclass(frozen=True)
class SweepTiming:
    executor: str
    workers: int
    runs: int
    wall_s: float
    startup_s: float = 0.0  # Ray: starting the local instance (not in wall_s)

    @property
    def runs_per_s(self) -> float:
        return self.runs / self.wall_s


def _timed_sweep(executor: str, workers: int, out: Path) -> SweepTiming:
    from explog.sweep import parse_grid, run_sweep, sweep_jobs

    jobs = sweep_jobs(
        [shipped(BENCH_ENV)],
        list(METHODS),
        list(SEEDS),
        out,
        grid=parse_grid([f"planner.time_cap_s={TIME_CAP_S}"]),
    )
    startup = 0.0
    if executor == "ray":
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        startup = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        report = run_sweep(jobs, executor=executor, workers=workers)
        wall = time.perf_counter() - t0
    finally:
        if executor == "ray":
            ray.shutdown()
    if report.failed:
        raise RuntimeError(f"bench sweep run failed: {report.failed[0][1]}")
    return SweepTiming(executor, workers, len(report.ran), wall, startup)


def sweep_scaling(executors: tuple[str, ...] = ("local", "ray")) -> list[SweepTiming]:
    """1 and 2 workers per executor, each from an empty output folder."""
    out: list[SweepTiming] = []
    with tempfile.TemporaryDirectory(prefix="explog-bench-sweep-") as tmp:
        for executor in executors:
            for workers in (1, 2):
                out.append(_timed_sweep(executor, workers, Path(tmp) / f"{executor}{workers}"))
    return out


def format_sweep_scaling(timings: list[SweepTiming]) -> str:
    runs = timings[0].runs
    lines = [
        f"env1, {', '.join(METHODS)} x seeds {SEEDS[0]}-{SEEDS[-1]} ({runs} runs), "
        f"time cap {TIME_CAP_S} s simulated, one thread per run",
        "| executor | workers | wall s | runs/s | vs 1 worker | start-up s |",
        "|---|---|---|---|---|---|",
    ]
    one = {t.executor: t for t in timings if t.workers == 1}
    for t in timings:
        ratio = t.runs_per_s / one[t.executor].runs_per_s
        startup = f"{t.startup_s:.1f}" if t.executor == "ray" else "-"
        lines.append(
            f"| {t.executor} | {t.workers} | {t.wall_s:.1f} | {t.runs_per_s:.3f} | "
            f"{ratio:.2f}x | {startup} |"
        )
    lines.append("target: 2 workers >= 1.6x one worker on two cores")
    return "\n".join(lines)
