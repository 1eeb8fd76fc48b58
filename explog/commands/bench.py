"""``explog bench``: print the project's benchmarks, one block per section.

Each section is a function that measures and prints its own block; :data:`SECTIONS` lists them
in print order. To add one, write ``def _my_section() -> None`` (printing its block, numbers
from a plain function elsewhere that tests can call) and append
``BenchSection("name", "one-line help", _my_section)`` to :data:`SECTIONS`.
``--only NAME`` runs a single section. A section may take the :class:`BenchOptions`
(``--envs``/``--methods`` subsets) as its one argument (``takes_options=True``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import typer

from explog.app import app, handles_input_errors
from explorer.errors import InputError


@dataclass(frozen=True)
class BenchSection:
    """One block of ``explog bench``."""

    name: str
    help: str
    run: Callable[..., None]  # measures and prints the block
    takes_options: bool = False  # run(options) instead of run()


@dataclass(frozen=True)
class BenchOptions:
    """Subsets for the sections that loop over plans and methods (the study)."""

    envs: tuple[str, ...] | None = None  # plan paths; None = the four evaluation plans
    methods: tuple[str, ...] | None = None  # None = all seven
    short: bool = False  # the short version of the sections that have one (the sweep)
    models: tuple[str, ...] | None = None  # prediction models; None = every named one


def _metrics_section() -> None:
    from explog.benchmarks.metrics import format_metrics_bench, run_metrics_bench

    print(format_metrics_bench(run_metrics_bench()))


def _logging_section() -> None:
    import dataclasses

    from explog.benchmarks.logging import (
        format_logging_budget,
        format_snapshot_cost,
        logging_budget,
        snapshot_cost,
    )
    from explorer.config import RunConfig
    from explorer.rollout import rollout
    from explorer.world.floorplan import load_plan

    config = RunConfig(env_path="datasets/environments/env1.json", method="I_m", seed=0)
    plan = load_plan(config.env_path)
    warm = dataclasses.replace(config, planner=dataclasses.replace(config.planner, time_cap_s=10))
    for _ in rollout(warm, plan=plan):  # load the compiled kernels before timing
        pass
    repeats = 3
    print(
        f"env1, I_m seed 0, MCAP + .rrd, with state snapshots (explog run's default); the "
        f"median-overhead run of {repeats} per writer"
    )
    for background in (False, True):
        runs = [
            logging_budget(
                lambda: rollout(config, plan=plan, snapshots=True), background=background
            )
            for _ in range(repeats)
        ]
        runs.sort(key=lambda b: b.overhead)
        print(format_logging_budget(runs[len(runs) // 2]))
        print(format_snapshot_cost(snapshot_cost(runs[len(runs) // 2], config, plan)))
        print(f"overheads of the {repeats} runs: " + ", ".join(f"{b.overhead:.1%}" for b in runs))
    # With predictions: the prediction patches dominate the log (one run, inline writer).
    from explog.service import load_predictor

    pi_m = dataclasses.replace(config, method="PI_m")
    predictor = load_predictor(pi_m)
    with_prediction = logging_budget(
        lambda: rollout(pi_m, plan=plan, predictor=predictor, snapshots=True)
    )
    print(
        "\nenv1, PI_m seed 0 (with predictions), MCAP + .rrd, with state snapshots, one run, "
        "inline writer"
    )
    print(format_logging_budget(with_prediction))
    print(format_snapshot_cost(snapshot_cost(with_prediction, pi_m, plan)))
    print(
        "snapshots let explog branch restore a decision instead of re-simulating the logged "
        "prefix (explog bench --only branch prints both costs); explog run --no-snapshots "
        "leaves them out"
    )


def _prediction_section() -> None:
    from explorer.training.latency import inference_benchmark, model_costs

    print("\n".join(inference_benchmark().lines()))
    print("network time per frontier of each prediction model (8 frontiers, best of 5; wall; cpu):")
    for cost in model_costs():
        print(cost.line())


def _step_section() -> None:
    from explog.benchmarks.step import step_breakdown
    from explorer.config import RunConfig

    config = RunConfig(env_path="datasets/environments/env1.json", method="PI_m", seed=0)
    print(f"env1, PI_m seed 0, shipped model {config.prediction.weights_path}, one thread")
    print(step_breakdown(config).format())


def _branch_section() -> None:
    from explog.benchmarks.branch import branch_cost, format_branch_cost

    print(format_branch_cost(branch_cost()))


def _sweep_section(options: BenchOptions) -> None:
    from explog.benchmarks.sweep import FULL, SHORT, short_requested, sweep_scaling

    plan = SHORT if options.short or short_requested() else FULL
    print(sweep_scaling(plan).format())


RELIABILITY = (
    "the reliability campaign is test tooling (tests/reliability/, not installed): run "
    "`.venv/bin/python -m tests.reliability` from the repository root (--ray: a Ray sweep "
    "too; --quick: its in-process part)"
)
"""What ``--only reliability`` says: the campaign moved out of the product."""


def _plan_size_section() -> None:
    from explog.benchmarks.plan_size import plan_size_bench

    print(plan_size_bench())


def _study_section(options: BenchOptions) -> None:
    from explog.benchmarks.study import STUDY_ENVS, run_study
    from explorer import registry
    from explorer.config import PREDICTION_MODELS

    envs = options.envs or STUDY_ENVS
    methods = options.methods or registry.SHIPPED_METRICS
    models = options.models or tuple(PREDICTION_MODELS)
    print(
        f"seed 0, no --score-all, MCAP inline, no .rrd, one thread; plans {', '.join(envs)}; "
        f"methods {', '.join(methods)}; prediction models {', '.join(models)} (each method "
        "that uses the network runs once per model)"
    )
    print(run_study(envs, methods, models=models).format())


SECTIONS: list[BenchSection] = [
    BenchSection(
        "metrics",
        "score every candidate viewpoint with I_v and I_m: compiled kernels vs numpy reference",
        _metrics_section,
    ),
    BenchSection(
        "logging",
        "what the MCAP log and the Rerun recording cost a run (env1), inline and in a child; "
        "KB/step without (I_m) and with predictions (PI_m)",
        _logging_section,
    ),
    BenchSection(
        "prediction",
        "MC-dropout inference, n_s = 10: fast path vs n_s full forward passes, 8 frontiers; "
        "the network time per frontier of cpu and fast",
        _prediction_section,
    ),
    BenchSection(
        "step",
        "median wall time of one PI_m decision step on env1: network, metrics, planning, logging",
        _step_section,
    ),
    BenchSection(
        "sweep",
        "runs/s of real runs (env2 PI_m and I_m) with 1 and 2 workers, process pool and local "
        "Ray, start-up timed apart; the 2 / 1 worker ratio against its 1.7x target",
        _sweep_section,
        takes_options=True,
    ),
    BenchSection(
        "branch",
        "a branch's wall time over the suffix it replaces (re-simulated prefix, env1 I_m)",
        _branch_section,
    ),
    BenchSection(
        "plan-size",
        "loading + rasterising a plan of 2000 to 20000 vertices: time per vertex stays flat",
        _plan_size_section,
    ),
    BenchSection(
        "study",
        "each method once on each evaluation plan; the headline reproduction's estimated wall time",
        _study_section,
        takes_options=True,
    ),
]


def run_bench(only: str | None = None, options: BenchOptions | None = None) -> list[str]:
    """Run every section (or only the named one) and return the names run."""
    from explorer import registry

    options = options or BenchOptions()
    names = [section.name for section in SECTIONS]
    if only == "reliability":
        raise InputError(RELIABILITY)
    if only is not None and only not in names:
        raise InputError(f"unknown bench section {only!r}; choose one of {', '.join(names)}")
    for method in options.methods or ():
        if method not in registry.names():
            raise InputError(
                f"unknown method {method!r} in --methods; choose from {', '.join(registry.names())}"
            )
    from explorer.config import PREDICTION_MODELS

    for model in options.models or ():
        if model not in PREDICTION_MODELS:
            raise InputError(
                f"unknown prediction model {model!r} in --models; choose from "
                f"{', '.join(PREDICTION_MODELS)}"
            )
    for env in options.envs or ():
        if not Path(env).is_file():
            raise InputError(f"floor plan not found in --envs: {env}")
    chosen = [s for s in SECTIONS if only is None or s.name == only]
    for k, section in enumerate(chosen):
        if k:
            print()
        print(f"== {section.name}: {section.help}")
        if section.takes_options:
            section.run(options)
        else:
            section.run()
    return [s.name for s in chosen]


@app.command("bench")
@handles_input_errors
def bench(
    only: str | None = typer.Option(
        None, "--only", help="Run one section: " + ", ".join(s.name for s in SECTIONS) + "."
    ),
    envs: str | None = typer.Option(
        None, "--envs", help="Comma-separated plan paths for the study (default: env1..env4)."
    ),
    methods: str | None = typer.Option(
        None, "--methods", help="Comma-separated methods for the study (default: all seven)."
    ),
    short: bool = typer.Option(
        False,
        "--short",
        help="Short versions where a section has one (sweep: a tiny plan, a format check, "
        "not a figure); also EXPLOG_BENCH_SHORT=1.",
    ),
    models: str | None = typer.Option(
        None,
        "--models",
        help="Comma-separated prediction models for the study (default: cpu,fast).",
    ),
) -> None:
    """Print benchmark figures (single-threaded), one block per section."""

    def split(text: str | None) -> tuple[str, ...] | None:
        return tuple(t.strip() for t in text.split(",") if t.strip()) if text else None

    run_bench(
        only,
        BenchOptions(envs=split(envs), methods=split(methods), short=short, models=split(models)),
    )
