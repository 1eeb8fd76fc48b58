"""``explog bench --only sweep``: how a sweep's throughput scales with workers, pool and Ray.

The plan (:data:`FULL`: env2, PI_m and I_m x seeds 0-3, the default time cap: 8 real runs,
about 70 s of one core per pass by single runs' CPU times) runs from empty folders with 1 and 2
workers on the local process pool and on a local Ray instance, through the sweep's own
executors and worker function (:func:`explog.executors.execute`, :func:`explog.sweep.run_job`;
only the resume check is left out, every folder being new). The PI_m runs come first, so that
two workers end together.

Start-up is timed apart from the runs:

- **executor start**: starting the local Ray instance (``ray.init``); the pool has none;
- **worker start-up**: from the first submission until every worker is ready: the process
  (forkserver fork or Ray worker), imports, the compiled kernels loaded from numba's cache and
  the model loaded, by one tiny warm-up run per method (2 s simulated) in each worker process.
  A worker then waits at a barrier (a file per worker) until all are ready;
- **runs**: from the barrier to the last run's end. runs/s = runs / that time, and the ratio
  2 workers / 1 worker of runs/s is the scaling, printed with the target (:data:`TARGET`).

CPU time is summed in the workers (``time.process_time`` around each run and warm-up; Ray's
workers are not the driver's children), the driver's own beside it. The machine, and the load
average at the start and the end, are printed with the figures: a load at the start above half
the CPUs (other jobs) makes the ratios say little about scaling, and the block says so.

``--short`` (or ``EXPLOG_BENCH_SHORT=1``): :data:`SHORT`, a tiny plan (env1, I_n x seeds 0-1,
5 s simulated) for a check of the section's output, not a figure.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from explorer.paths import ENVIRONMENTS, shipped

TARGET = 1.7
"""2 workers / 1 worker in runs/s on two cores (issue 27)."""

SHORT_ENV = "EXPLOG_BENCH_SHORT"
"""Set to 1: ``explog bench`` runs the short version of the sections that have one."""

BARRIER_TIMEOUT_S = 600.0
EXECUTOR_NAMES = {"local": "process pool", "ray": "local Ray"}


@dataclass(frozen=True)
class SweepPlan:
    """The runs each (executor, workers) pass makes."""

    env: str
    methods: tuple[str, ...]  # longest first: two workers then end together
    seeds: tuple[int, ...]
    time_cap_s: str | None = None  # simulated; None: the default cap
    warmup_cap_s: str = "2"  # each worker's warm-up run per method

    def describe(self) -> str:
        cap = f"time cap {self.time_cap_s} s simulated" if self.time_cap_s else "default time cap"
        seeds = f"{self.seeds[0]}-{self.seeds[-1]}" if len(self.seeds) > 1 else str(self.seeds[0])
        return (
            f"{Path(self.env).stem}, {', '.join(self.methods)} x seeds {seeds} "
            f"({len(self.methods) * len(self.seeds)} runs), {cap}, one thread per run"
        )


FULL = SweepPlan(f"{ENVIRONMENTS}/env2.json", ("PI_m", "I_m"), (0, 1, 2, 3))
SHORT = SweepPlan(f"{ENVIRONMENTS}/env1.json", ("I_n",), (0, 1), time_cap_s="5", warmup_cap_s="1")


def short_requested() -> bool:
    return os.environ.get(SHORT_ENV, "").strip().lower() not in ("", "0", "false", "no")


@dataclass(frozen=True)
class SweepTiming:
    """One (executor, workers) pass."""

    executor: str
    workers: int
    runs: int
    runs_s: float  # from all workers ready to the last run's end
    worker_startup_s: float  # first submission -> all workers ready
    executor_start_s: float = 0.0  # Ray: ray.init; the pool: 0
    runs_cpu_s: float = 0.0  # worker CPU time of the runs
    warmup_cpu_s: float = 0.0  # worker CPU time of the warm-ups (imports, kernels, model)
    total_s: float = 0.0  # the whole pass, start-up included

    @property
    def runs_per_s(self) -> float:
        return self.runs / self.runs_s if self.runs_s > 0 else float("nan")


@dataclass(frozen=True)
class SweepScaling:
    plan: SweepPlan
    timings: list[SweepTiming]
    machine: str
    load_start: tuple[float, float, float]
    load_end: tuple[float, float, float]
    driver_cpu_s: float
    wall_s: float

    def ratio(self, executor: str) -> float | None:
        by = {t.workers: t for t in self.timings if t.executor == executor}
        if 1 not in by or 2 not in by:
            return None
        return by[2].runs_per_s / by[1].runs_per_s

    def format(self) -> str:
        return format_sweep_scaling(self)


@dataclass(frozen=True)
class BenchJob:
    """A sweep job with what its worker does first: one warm-up run per method, then the
    barrier (``workers`` ready files in ``barrier``)."""

    job: Any  # explog.sweep.SweepJob
    warmups: tuple[Any, ...]
    barrier: str
    workers: int


_ready: dict[str, Any] | None = None  # this worker process's warm-up, once


def _warm_up(bj: BenchJob) -> dict[str, Any]:
    from explog.sweep import run_job

    t0, c0 = time.time(), time.process_time()
    for warm in bj.warmups:
        out = Path(bj.barrier).parent / "warmup" / str(os.getpid()) / warm.config.method
        result = run_job(dataclasses.replace(warm, out_dir=out))
        if "error" in result:
            raise RuntimeError(f"bench warm-up run failed: {result['error']}")
    ready = time.time()
    info = {"pid": os.getpid(), "started": t0, "ready": ready, "cpu": time.process_time() - c0}
    barrier = Path(bj.barrier)
    (barrier / f"{os.getpid()}.json").write_text(json.dumps(info))
    deadline = time.monotonic() + BARRIER_TIMEOUT_S
    while len(list(barrier.glob("*.json"))) < bj.workers:
        if time.monotonic() > deadline:
            raise RuntimeError(f"bench barrier: fewer than {bj.workers} workers got ready")
        time.sleep(0.02)
    return {**info, "released": time.time()}


def bench_run(bj: BenchJob) -> dict[str, Any]:
    """Worker: the warm-up and barrier once per process, then the sweep's own ``run_job``,
    timed (wall clock comparable across the machine's processes, CPU of this process)."""
    global _ready
    from explog.sweep import run_job

    try:
        if _ready is None:
            _ready = _warm_up(bj)
    except Exception as exc:  # noqa: BLE001 - reported as the run's error
        return {"error": f"{type(exc).__name__}: {exc}"}
    start, c0 = time.time(), time.process_time()
    result = run_job(bj.job)
    return {
        **result,
        "bench_start": start,
        "bench_end": time.time(),
        "bench_cpu": time.process_time() - c0,
        "bench_worker": _ready,
    }


def _jobs(plan: SweepPlan, out: Path, workers: int) -> list[BenchJob]:
    from explog.sweep import parse_grid, sweep_jobs

    def make(seeds: tuple[int, ...], folder: Path, cap: str | None) -> list[Any]:
        grid = parse_grid([f"planner.time_cap_s={cap}"]) if cap else []
        return sweep_jobs([shipped(plan.env)], list(plan.methods), list(seeds), folder, grid=grid)

    runs = make(plan.seeds, out / "runs", plan.time_cap_s)
    warmups = tuple(make((plan.seeds[0],), out / "warmup", plan.warmup_cap_s))
    barrier = out / "barrier"
    barrier.mkdir(parents=True)
    ready_needed = min(workers, len(runs))
    return [BenchJob(job, warmups, str(barrier), ready_needed) for job in runs]


def timed_pass(plan: SweepPlan, executor: str, workers: int, out: Path) -> SweepTiming:
    """One pass of ``plan`` on ``executor`` with ``workers``, from an empty folder."""
    from explog.executors import execute

    jobs = _jobs(plan, out, workers)
    t_pass = time.time()
    executor_start = 0.0
    if executor == "ray":
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        executor_start = time.perf_counter() - t0
    results: list[dict[str, Any]] = []
    try:
        t_submit = time.time()
        for _job, result in execute(jobs, bench_run, executor=executor, workers=workers):
            if "error" in result:
                raise RuntimeError(f"bench sweep run failed: {result['error']}")
            results.append(result)
    finally:
        if executor == "ray":
            ray.shutdown()
    total = time.time() - t_pass
    ready = {r["bench_worker"]["pid"]: r["bench_worker"] for r in results}
    all_ready = max(w["ready"] for w in ready.values())
    released = min(w["released"] for w in ready.values())
    last_end = max(r["bench_end"] for r in results)
    return SweepTiming(
        executor,
        workers,
        len(results),
        runs_s=last_end - released,
        worker_startup_s=all_ready - t_submit,
        executor_start_s=executor_start,
        runs_cpu_s=sum(r["bench_cpu"] for r in results),
        warmup_cpu_s=sum(w["cpu"] for w in ready.values()),
        total_s=total,
    )


def machine() -> str:
    """CPU model, CPU count (and how many this process may use), OS and host name."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    count = os.cpu_count() or 0
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else count
    cpus = f"{count} CPUs" + (f" ({usable} usable)" if usable != count else "")
    return f"{model}, {cpus}, {platform.system()} {platform.release()}, host {platform.node()}"


def sweep_scaling(
    plan: SweepPlan = FULL,
    executors: tuple[str, ...] = ("local", "ray"),
    *,
    on_pass: Callable[[SweepTiming], None] | None = None,
) -> SweepScaling:
    """1 and 2 workers per executor, each pass from an empty folder."""
    load_start = os.getloadavg()
    t0, c0 = time.perf_counter(), time.process_time()
    timings: list[SweepTiming] = []
    with tempfile.TemporaryDirectory(prefix="explog-bench-sweep-") as tmp:
        for executor in executors:
            for workers in (1, 2):
                timing = timed_pass(plan, executor, workers, Path(tmp) / f"{executor}{workers}")
                timings.append(timing)
                if on_pass is not None:
                    on_pass(timing)
    return SweepScaling(
        plan,
        timings,
        machine(),
        load_start,
        os.getloadavg(),
        driver_cpu_s=time.process_time() - c0,
        wall_s=time.perf_counter() - t0,
    )


def _load(load: tuple[float, float, float]) -> str:
    return " / ".join(f"{x:.2f}" for x in load) + " (1 / 5 / 15 min)"


def format_sweep_scaling(result: SweepScaling) -> str:
    lines = [
        f"machine: {result.machine}",
        f"load average at start: {_load(result.load_start)}",
        f"plan: {result.plan.describe()}; every pass from empty folders",
        "start-up apart: executor start = ray.init; worker start-up = first submission to every "
        "worker ready (process, imports, compiled kernels, model: a warm-up run per method); "
        "runs s = all workers ready to the last run's end",
        "| executor | workers | executor start s | worker start-up s | runs s | runs/s | "
        "CPU s runs | CPU s warm-up | pass s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for t in result.timings:
        start = f"{t.executor_start_s:.1f}" if t.executor == "ray" else "-"
        lines.append(
            f"| {EXECUTOR_NAMES.get(t.executor, t.executor)} | {t.workers} | {start} | "
            f"{t.worker_startup_s:.1f} | {t.runs_s:.1f} | {t.runs_per_s:.3f} | "
            f"{t.runs_cpu_s:.1f} | {t.warmup_cpu_s:.1f} | {t.total_s:.1f} |"
        )
    for executor in dict.fromkeys(t.executor for t in result.timings):
        ratio = result.ratio(executor)
        if ratio is None:
            continue
        verdict = "met" if ratio >= TARGET else "NOT met"
        lines.append(
            f"{EXECUTOR_NAMES.get(executor, executor)}: 2 workers / 1 worker = {ratio:.2f}x "
            f"runs/s (target >= {TARGET}x on two cores: {verdict})"
        )
    lines.append(f"load average at end: {_load(result.load_end)}")
    runs_cpu = sum(t.runs_cpu_s for t in result.timings)
    warm_cpu = sum(t.warmup_cpu_s for t in result.timings)
    lines.append(
        f"CPU time: runs {runs_cpu:.1f} s, worker warm-ups {warm_cpu:.1f} s (workers), "
        f"driver {result.driver_cpu_s:.1f} s; section wall time {result.wall_s:.1f} s"
    )
    cores = os.cpu_count() or 1
    if result.load_start[0] > 0.5 * cores:  # at the end it counts the bench's own workers
        lines.append(
            f"note: load average {result.load_start[0]:.2f} at the start on {cores} CPUs: other "
            "work shared the cores, so these figures are not valid as scaling figures; rerun on "
            "a quiet machine"
        )
    if result.plan == SHORT:
        lines.append(f"short version ({SHORT_ENV}=1 / --short): a format check, not a figure")
    elif result.plan != FULL:
        lines.append("not the bench's plan (FULL): not a figure")
    return "\n".join(lines)
