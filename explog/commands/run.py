"""``explog run``: one exploration run, written to an MCAP log and a Rerun recording."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from explog.app import app, handles_input_errors
from explorer.config import RunConfig, with_values
from explorer.paths import resolve_data_path
from explorer.records import RunStatus, RunSummary, StepRecord


@dataclass(frozen=True)
class RunResult:
    """What one run produced."""

    summary: RunSummary
    mcap_path: Path
    rrd_path: Path | None
    logging_s: float  # wall time spent in the writers


def build_config(
    env: Path,
    method: str = "I_m",
    seed: int = 0,
    *,
    score_all: bool = False,
    weights: Path | None = None,
    **values: Any,
) -> RunConfig:
    """A RunConfig for a plan (for code and tests; the CLI parses into RunConfig directly).

    ``values`` are further fields by dotted name with dots as ``__``
    (``planner__time_cap_s=60``). Validation errors are InputError.
    """
    fields = {name.replace("__", "."): value for name, value in values.items()}
    if weights is not None:
        fields["prediction.weights_path"] = str(weights)
    config = RunConfig(env_path=str(env), method=method, seed=seed, score_all=score_all)
    return with_values(config, fields)


def load_predictor(config: RunConfig):  # type: ignore[no-untyped-def]
    """The prediction model, when the run needs it (torch is imported only then)."""
    if not config.uses_prediction:
        return None
    import torch

    from explorer.prediction.infer import Predictor

    torch.set_num_threads(1)  # docs/method.md section 9: one compute thread per run
    weights = resolve_data_path(config.prediction.weights_path)
    return Predictor.load(weights, device=config.prediction.device)


def run_experiment(
    config: RunConfig,
    out_dir: Path,
    *,
    name: str = "run",
    rrd: bool = True,
    overwrite: bool = False,
    progress: bool = False,
    background: bool = True,
) -> RunResult:
    """Explore with ``config`` and write ``out_dir/NAME.mcap`` (+ ``NAME.rrd``).

    ``background`` writes the logs in a child process (on another core); sweeps, whose
    parallelism already comes from processes, write inline.
    """
    from explog.signals import stop_on_signals
    from explorer.rollout import rollout
    from explorer.world.floorplan import load_plan
    from recorder import BackgroundRunWriter, RunWriter

    with stop_on_signals() as stop:
        plan = load_plan(config.env_path)
        predictor = load_predictor(config)
        writer_type = BackgroundRunWriter if background else RunWriter
        writer = writer_type(out_dir, name=name, rrd=rrd, overwrite=overwrite)
        summary: RunSummary | None = None
        logging_s = 0.0
        bar = _progress(config, progress)
        try:
            for record in rollout(config, plan=plan, predictor=predictor, should_stop=stop):
                t0 = time.perf_counter()
                writer.write(record)
                logging_s += time.perf_counter() - t0
                if isinstance(record, StepRecord) and bar is not None:
                    bar.n = round(record.coverage * 100, 1)
                    bar.set_postfix(step=record.step, sim_s=f"{record.sim_time_s:.0f}")
                    bar.refresh()
                if isinstance(record, RunSummary):
                    summary = record
        finally:
            stop.hard_stop = False  # a further signal must not cut the close in half
            if bar is not None:
                bar.close()
            writer.close()
    assert summary is not None
    return RunResult(summary, writer.mcap_path, writer.rrd_path if rrd else None, logging_s)


def _progress(config: RunConfig, enabled: bool):  # type: ignore[no-untyped-def]
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=100.0, desc=f"{config.method} coverage %", unit="%", file=sys.stderr)


def format_summary(result: RunResult) -> str:
    s = result.summary
    lines = [
        f"status            {s.status}",
        f"exploration time  {s.exploration_time_s:.1f} s (simulated)",
        f"coverage          {s.coverage:.4f}",
        f"decision steps    {s.decision_steps}",
        f"path length       {s.path_length_m:.2f} m",
        f"wall time         {s.wall_time_s:.2f} s (logging {result.logging_s:.2f} s)",
        f"log               {result.mcap_path}",
    ]
    if result.rrd_path is not None:
        lines.append(f"recording         {result.rrd_path}")
    return "\n".join(lines)


@app.command(
    "run",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    add_help_option=False,
)
@handles_input_errors
def run_command(ctx: typer.Context) -> None:
    """Explore one floor plan to the end and print the summary (every RunConfig field is an
    option: explog run --help)."""
    from explog.runargs import parse_run_args

    args = parse_run_args(list(ctx.args))
    from explog.signals import Interrupted

    out, name = args.out, args.name
    try:
        result = run_experiment(
            args.config,
            out,
            name=name,
            rrd=args.rrd,
            overwrite=args.overwrite,
            progress=args.progress,
        )
    except Interrupted:  # a second signal: the log was still closed, as interrupted
        print(f"explog: interrupted; {out / (name + '.mcap')} closed", file=sys.stderr)
        raise typer.Exit(code=130) from None
    print(format_summary(result))
    if result.summary.status is RunStatus.INTERRUPTED:  # SIGINT/SIGTERM: log closed cleanly
        raise typer.Exit(code=130)
