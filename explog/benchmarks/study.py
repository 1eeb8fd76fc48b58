"""The study benchmark behind ``explog bench --only study``: what a reproduction costs.

:func:`run_study` runs each method once on each evaluation plan (seed 0, no ``--score-all``,
MCAP written inline to a temporary folder, no Rerun recording, one compute thread) and
measures, per run: wall time, the median wall time of a decision step, simulated seconds per
wall second, the network's share of the wall time and, where the predictor caches, its hit rate.

A *decision step* is one cycle of the rollout: deciding (frontiers, network, layers, viewpoints,
metrics, path: the rollout's ``step_s``) and then driving, scanning and mapping until the next
decision, logging included; its wall time is measured from one StepRecord to the next (the last
one to the end of the run), so the steps add up to the run. This is the issue's "22.0 s for 83
steps" measure. The median of ``step_s`` alone (the decision's compute) is printed beside it.

The headline reproduction is 4 plans x 7 methods x 10 seeds, all with ``--score-all``. With
``--score-all`` every decision step scores every metric, so every method pays the network. Per
plan, one calibration run (PI_m with ``--score-all``, seed 0) gives the mean wall time of such a
step; a method's ``--score-all`` run is then estimated as its own run's wall time outside the
decision steps (simulation, mapping, logging) plus its number of steps times that mean. The
reproduction's estimate is the sum over plans and methods, times 10 seeds, over 2 workers
(one run per core; seed 0 stands for the other seeds).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from explorer import registry
from explorer.config import RunConfig, with_values
from explorer.records import RunSummary, StepRecord

STUDY_ENVS = tuple(f"datasets/environments/env{k}.json" for k in (1, 2, 3, 4))
HEADLINE_SEEDS = 10
HEADLINE_WORKERS = 2


@dataclass(frozen=True)
class StudyRun:
    """One run of the study."""

    env: str  # plan stem, e.g. env3
    method: str
    score_all: bool
    wall_s: float  # rollout + inline MCAP logging
    sim_s: float
    steps: int
    step_s: list[float]  # per decision step, the rollout's step_s (compute of the decision)
    cycle_s: list[float]  # per decision step, StepRecord to StepRecord (the decision step)
    cycle_cpu_s: list[float]  # the same steps in this process's CPU time
    cpu_s: float  # CPU time of the whole run (rollout + logging)
    decide_cpu_s: list[float]  # per decision step, CPU time of the decision's compute
    network_step_s: list[float]  # per decision step, the network's wall time (0 without one)
    frontiers: list[int]  # per decision step, the number of frontiers
    encoder_s: float  # the network's encoder passes, total over the run (wall)
    decoder_s: float  # its MC-dropout decoder passes, total over the run (wall)
    predicted_frontiers: int  # frontiers the network predicted over the run
    cache_hits: int | None  # predictor cache hits / lookups, None without a cache
    cache_lookups: int | None
    status: str
    model: str = "cpu"  # prediction.model of the run (a method without prediction: cpu)

    @property
    def label(self) -> str:
        """The row label: the method, with the prediction model where it is not cpu."""
        return self.method if self.model == "cpu" else f"{self.method} ({self.model})"

    @property
    def network_s(self) -> float:
        """The network's wall time over the run."""
        return sum(self.network_step_s)

    @property
    def median_step_s(self) -> float:
        """Median wall time of a decision step (decide + drive to the next decision)."""
        return statistics.median(self.cycle_s) if self.cycle_s else 0.0

    @property
    def median_step_cpu_s(self) -> float:
        """Median CPU time of a decision step (robust to a loaded machine)."""
        return statistics.median(self.cycle_cpu_s) if self.cycle_cpu_s else 0.0

    @property
    def outside_steps_cpu_s(self) -> float:
        """CPU time not spent deciding: simulation, mapping, logging."""
        return self.cpu_s - sum(self.decide_cpu_s)

    @property
    def median_decide_s(self) -> float:
        """Median wall time of the decision's compute alone."""
        return statistics.median(self.step_s) if self.step_s else 0.0

    @property
    def outside_steps_s(self) -> float:
        """Wall time not spent deciding: simulation, mapping, logging."""
        return self.wall_s - sum(self.step_s)


def _env_root() -> Path:
    return Path(__file__).resolve().parents[2]


def study_run(config: RunConfig, *, predictor: object | None, stop_after_steps: int | None = None):  # type: ignore[no-untyped-def]
    """Run ``config`` (MCAP inline, no .rrd) and return a :class:`StudyRun`."""
    from explorer.rollout import rollout
    from explorer.world.floorplan import load_plan
    from recorder import RunWriter

    plan = load_plan(config.env_path)
    stats0 = _cache_stats(predictor)
    net0 = _network_stats(predictor)
    steps: list[StepRecord] = []
    summary: RunSummary | None = None
    sim_s = 0.0
    arrivals: list[float] = []
    arrivals_cpu: list[float] = []
    decide_cpu: list[float] = []
    with tempfile.TemporaryDirectory(prefix="explog-study-") as tmp:
        writer = RunWriter(Path(tmp), name="study", rrd=False)
        t0 = time.perf_counter()
        c0 = last_cpu = time.process_time()
        try:
            for record in rollout(config, plan=plan, predictor=predictor):  # type: ignore[arg-type]
                if isinstance(record, StepRecord):
                    # The step's decision started step_s before its record arrived.
                    arrivals.append(time.perf_counter() - record.timings_s.step_s)
                    now = time.process_time()
                    # The decision ran between the previous record's write and this arrival.
                    arrivals_cpu.append(last_cpu)
                    decide_cpu.append(now - last_cpu)
                    steps.append(record)
                    sim_s = record.sim_time_s
                    if stop_after_steps is not None and len(steps) >= stop_after_steps:
                        break
                if isinstance(record, RunSummary):
                    summary = record
                    sim_s = record.exploration_time_s
                writer.write(record)
                last_cpu = time.process_time()
        finally:
            writer.close()
        wall_s = time.perf_counter() - t0
        cpu_s = time.process_time() - c0
    ends_cpu = [*arrivals_cpu[1:], c0 + cpu_s]
    cycles_cpu = [b - a for a, b in zip(arrivals_cpu, ends_cpu, strict=True)]
    ends = [*arrivals[1:], t0 + wall_s]
    cycles = [b - a for a, b in zip(arrivals, ends, strict=True)]
    stats1 = _cache_stats(predictor)
    net1 = _network_stats(predictor)
    hits = lookups = None
    if stats0 is not None and stats1 is not None:
        hits, lookups = stats1[0] - stats0[0], stats1[1] - stats0[1]
    return StudyRun(
        env=Path(config.env_path).stem,
        method=config.method,
        score_all=config.score_all,
        wall_s=wall_s,
        sim_s=sim_s,
        steps=len(steps),
        step_s=[s.timings_s.step_s for s in steps],
        cycle_s=cycles,
        cycle_cpu_s=cycles_cpu,
        cpu_s=cpu_s,
        decide_cpu_s=decide_cpu,
        network_step_s=[s.timings_s.network_s or 0.0 for s in steps],
        frontiers=[s.frontiers.count for s in steps],
        encoder_s=net1[0] - net0[0],
        decoder_s=net1[1] - net0[1],
        predicted_frontiers=net1[2] - net0[2],
        cache_hits=hits,
        cache_lookups=lookups,
        status=str(summary.status) if summary is not None else "partial",
        model=config.prediction.model if config.uses_network else "cpu",
    )


def _network_stats(predictor: object | None) -> tuple[float, float, int]:
    """(encoder s, decoder s, frontiers) so far, zeros for a predictor that does not count."""
    stats = getattr(predictor, "network_stats", None)
    if stats is None:
        return (0.0, 0.0, 0)
    got = stats()
    return (got.encoder_s, got.decoder_s, got.frontiers)


@dataclass(frozen=True)
class NetworkBudget:
    """What the 3x target leaves the network, against what it costs (one plan, wall times).

    ``budget_step_s`` = 3 x I_m's median decision step - the median of PI_m's decision steps
    less their network time: the network time a median PI_m step may have. Per frontier it is
    divided by PI_m's median number of frontiers per step.
    """

    env: str
    im_step_s: float
    pim_outside_s: float  # median PI_m decision step less its network time
    network_median_s: float  # median network time of a PI_m step
    median_frontiers: float
    encoder_per_frontier_s: float
    decoder_per_frontier_s: float  # all n_s passes
    model: str = "cpu"

    @property
    def model_tag(self) -> str:
        return "" if self.model == "cpu" else f" ({self.model})"

    @property
    def budget_step_s(self) -> float:
        return 3.0 * self.im_step_s - self.pim_outside_s

    @property
    def budget_per_frontier_s(self) -> float:
        return self.budget_step_s / max(self.median_frontiers, 1.0)

    @property
    def per_frontier_s(self) -> float:
        return self.encoder_per_frontier_s + self.decoder_per_frontier_s

    @property
    def over_budget(self) -> float | None:
        """Measured network cost per frontier / budget per frontier (None: no budget left)."""
        if self.budget_step_s <= 0:
            return None
        return self.per_frontier_s / self.budget_per_frontier_s

    def format(self) -> str:
        """Two lines: the budget, and the measured cost against it."""
        budget = (
            f"  {self.env}{self.model_tag}  budget: 3 x {self.im_step_s * 1e3:.1f} ms (I_m step) - "
            f"{self.pim_outside_s * 1e3:.1f} ms (PI_m step outside the network) = "
            f"{self.budget_step_s * 1e3:.1f} ms per step"
        )
        over = self.over_budget
        if over is None:
            budget += ": none left, even a free network misses the target"
        else:
            budget += (
                f" = {self.budget_per_frontier_s * 1e3:.2f} ms per frontier "
                f"({self.median_frontiers:g} frontiers per step)"
            )
        cost = (
            f"        cost: {self.per_frontier_s * 1e3:.1f} ms per frontier (encoder "
            f"{self.encoder_per_frontier_s * 1e3:.1f}, decoder passes "
            f"{self.decoder_per_frontier_s * 1e3:.1f}), "
            f"{self.network_median_s * 1e3:.1f} ms per step"
        )
        if over is not None:
            enc = self.encoder_per_frontier_s / self.budget_per_frontier_s
            cost += f": {over:.1f}x the budget (the encoder alone {enc:.1f}x)"
        return budget + "\n" + cost


def network_budget(pim: StudyRun, im: StudyRun) -> NetworkBudget | None:
    """The :class:`NetworkBudget` of one plan's PI_m and I_m runs (None without network data)."""
    if not pim.cycle_s or not im.cycle_s or pim.predicted_frontiers <= 0:
        return None
    outside = [c - n for c, n in zip(pim.cycle_s, pim.network_step_s, strict=True)]
    return NetworkBudget(
        env=pim.env,
        im_step_s=im.median_step_s,
        pim_outside_s=statistics.median(outside),
        network_median_s=statistics.median(pim.network_step_s),
        median_frontiers=float(statistics.median(pim.frontiers)),
        encoder_per_frontier_s=pim.encoder_s / pim.predicted_frontiers,
        decoder_per_frontier_s=pim.decoder_s / pim.predicted_frontiers,
        model=pim.model,
    )


def _cache_stats(predictor: object | None) -> tuple[int, int] | None:
    stats = getattr(predictor, "cache_stats", None)
    return None if stats is None else stats()


@dataclass(frozen=True)
class StudyResult:
    runs: list[StudyRun]
    calibration: dict[str, StudyRun]  # per plan: PI_m --score-all

    def headline_estimate_s(self, *, cpu: bool = False) -> float | None:
        """Estimated wall time of the headline reproduction with 2 workers (None if partial).

        ``cpu``: from CPU times instead of wall times (what an otherwise idle machine gives).
        """
        total = 0.0
        runs = [r for r in self.runs if r.model == "cpu"]  # the headline's model
        envs = {r.env for r in runs}
        for r in runs:
            cal = self.calibration.get(r.env)
            if cal is None or not cal.step_s:
                return None
            if cpu:
                mean_all = sum(cal.decide_cpu_s) / len(cal.decide_cpu_s)
                total += r.outside_steps_cpu_s + r.steps * mean_all
            else:
                mean_all = sum(cal.step_s) / len(cal.step_s)
                total += r.outside_steps_s + r.steps * mean_all
        if len(envs) != 4 or len(runs) != 4 * len(registry.SHIPPED_METRICS):
            return None
        return total * HEADLINE_SEEDS / HEADLINE_WORKERS

    def ratios(self, env: str) -> dict[str, tuple[float, float]]:
        """Per prediction model: PI_m / I_m median decision step of ``env`` (wall, cpu)."""
        im = next((r for r in self.runs if r.env == env and r.label == "I_m"), None)
        out: dict[str, tuple[float, float]] = {}
        if im is None or im.median_step_s <= 0 or im.median_step_cpu_s <= 0:
            return out
        for r in self.runs:
            if r.env == env and r.method == "PI_m":
                out[r.model] = (
                    r.median_step_s / im.median_step_s,
                    r.median_step_cpu_s / im.median_step_cpu_s,
                )
        return out

    def format(self) -> str:
        lines = [
            "wall = elapsed time; cpu = this process's CPU time (on a machine loaded by other",
            "work, cpu is what an idle machine would give; on an idle one both agree)",
            "env   method      steps  status    wall s   cpu s  median step s   (cpu)  decide s"
            "  sim s/wall s  network  cache",
        ]
        for r in self.runs:
            lines.append(_row(r))
        lines.append("(* = --score-all; step = decide + drive to the next decision)")
        if self.calibration:
            lines.append("calibration (PI_m --score-all, seed 0):")
            for cal in self.calibration.values():
                lines.append(_row(cal))
        lines.append("PI_m / I_m median decision step (wall; cpu):")
        by = {(r.env, r.label): r for r in self.runs}
        envs = sorted({r.env for r in self.runs})
        models = list(dict.fromkeys(r.model for r in self.runs if r.method == "PI_m"))
        pims = [f"PI_m ({m})" if m != "cpu" else "PI_m" for m in models]
        for env in envs:
            im = by.get((env, "I_m"))
            for label in pims:
                pim = by.get((env, label))
                if pim is None or im is None or im.median_step_s <= 0:
                    continue
                if im.median_step_cpu_s <= 0:
                    continue
                ratio = pim.median_step_s / im.median_step_s
                ratio_cpu = pim.median_step_cpu_s / im.median_step_cpu_s
                ok = "met" if max(ratio, ratio_cpu) <= 3.0 else "NOT met"
                name = f"  {env}" + (f"  {pim.model:5}" if len(models) > 1 else "")
                lines.append(
                    f"{name}  {pim.median_step_s:.4f} / {im.median_step_s:.4f} s = {ratio:.2f}x;"
                    f" {pim.median_step_cpu_s:.4f} / {im.median_step_cpu_s:.4f} s = "
                    f"{ratio_cpu:.2f}x  (target <= 3x: {ok})"
                )
        if len(models) > 1:
            lines.append(
                "3x target per plan, side by side (PI_m / I_m median decision step, wall; cpu):"
            )
            lines.append("  plan   " + "".join(f"{m:24}" for m in models))
            for env in envs:
                got = self.ratios(env)
                cells = []
                for m in models:
                    if m not in got:
                        cells.append(f"{'-':24}")
                        continue
                    w, c = got[m]
                    mark = "met" if max(w, c) <= 3.0 else "NOT met"
                    cells.append(f"{f'{w:.2f}x; {c:.2f}x {mark}':24}")
                lines.append(f"  {env:6} " + "".join(cells))
        budgets = [
            b
            for env in envs
            for label in pims
            if (pim := by.get((env, label))) is not None
            and (im := by.get((env, "I_m"))) is not None
            and (b := network_budget(pim, im)) is not None
        ]
        if budgets:
            lines.append(
                "network budget of the 3x target (what a median PI_m step may spend on the "
                "network):"
            )
            lines.extend(b.format() for b in budgets)
        est, est_cpu = self.headline_estimate_s(), self.headline_estimate_s(cpu=True)
        if est is None or est_cpu is None:
            lines.append(
                "headline reproduction estimate: needs all 4 plans x 7 methods (subset run)"
            )
        else:
            ok = "met" if est_cpu <= 20 * 60 else "NOT met"
            lines.append(
                f"headline reproduction (4 plans x 7 methods x {HEADLINE_SEEDS} seeds, "
                f"--score-all, {HEADLINE_WORKERS} workers): ~{est / 60:.1f} min from wall times, "
                f"~{est_cpu / 60:.1f} min from CPU times (target <= 20 min: {ok})"
            )
        return "\n".join(lines)


def _row(r: StudyRun) -> str:
    cache = "-"
    if r.cache_lookups and r.cache_hits is not None:
        cache = f"{r.cache_hits / r.cache_lookups:.1%} of {r.cache_lookups}"
    name = r.label + ("*" if r.score_all else "")
    share = r.network_s / r.wall_s if r.wall_s > 0 else 0.0
    speed = r.sim_s / r.wall_s if r.wall_s > 0 else 0.0
    return (
        f"{r.env:5} {name:11} {r.steps:5}  {r.status:8} {r.wall_s:7.2f} {r.cpu_s:7.2f}"
        f"  {r.median_step_s:13.4f} {r.median_step_cpu_s:7.4f}  {r.median_decide_s:8.4f}"
        f"  {speed:12.1f}  {share:7.1%}  {cache}"
    )


def run_study(
    envs: Sequence[str] = STUDY_ENVS,
    methods: Sequence[str] | None = None,
    *,
    calibrate: bool = True,
    progress: bool = True,
    time_cap_s: float | None = None,
    models: Sequence[str] = ("cpu",),
) -> StudyResult:
    """Run the study (see the module doc); ``envs``/``methods`` select a subset.

    ``time_cap_s`` caps every run's simulated time (tests; the benchmark runs uncapped).
    ``methods`` defaults to the seven shipped metrics. ``models``: prediction models
    (``prediction.model``); each method that uses the network runs once per model, right
    after the cpu runs of its plan (the first model is the one the other figures use).
    """
    methods = registry.SHIPPED_METRICS if methods is None else tuple(methods)
    import torch

    from explog.service import load_predictor

    torch.set_num_threads(1)
    root = _env_root()
    runs: list[StudyRun] = []
    calibration: dict[str, StudyRun] = {}
    predictor = None
    # Warm up the compiled kernels and the predictor outside the timed runs.
    first_env = envs[0] if Path(envs[0]).exists() else str(root / envs[0])
    first = RunConfig(env_path=first_env, method="PI_m", seed=0)
    predictor = load_predictor(first)
    study_run(replace(first, score_all=True), predictor=predictor, stop_after_steps=1)
    for method in ("I_m", "PI_m"):  # the single-FSMI kernel is a kernel of its own
        study_run(replace(first, method=method), predictor=predictor, stop_after_steps=1)
    others = {}
    for model in [m for m in models if m != "cpu"]:
        other = with_values(first, {"prediction.model": model})
        others[model] = load_predictor(other)
        study_run(other, predictor=others[model], stop_after_steps=1)

    def make(path: str, method: str, score_all: bool = False, model: str = "cpu") -> RunConfig:
        config = RunConfig(env_path=path, method=method, seed=0, score_all=score_all)
        if model != "cpu":
            config = with_values(config, {"prediction.model": model})
        if time_cap_s is None:
            return config
        return replace(config, planner=replace(config.planner, time_cap_s=time_cap_s))

    for env in envs:
        path = env if Path(env).exists() else str(root / env)
        for method in methods:
            config = make(path, method)
            run = study_run(
                config, predictor=predictor if registry.get(method).needs_prediction else None
            )
            runs.append(run)
            if progress:
                print(_row(run), flush=True)
        for model, other_predictor in others.items():
            for method in methods:
                if not registry.get(method).needs_prediction:
                    continue
                run = study_run(make(path, method, model=model), predictor=other_predictor)
                runs.append(run)
                if progress:
                    print(_row(run), flush=True)
        if calibrate:
            cal = study_run(make(path, "PI_m", score_all=True), predictor=predictor)
            calibration[cal.env] = cal
            if progress:
                print(_row(cal), flush=True)
    return StudyResult(runs=runs, calibration=calibration)
