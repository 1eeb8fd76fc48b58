"""``explog run``: one exploration run, written to an MCAP log and a Rerun recording."""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, handles_input_errors
from explorer.config import METHODS, RunConfig
from explorer.errors import InputError
from explorer.records import RunSummary, StepRecord


@dataclass(frozen=True)
class RunResult:
    """What one run produced."""

    summary: RunSummary
    mcap_path: Path
    rrd_path: Path | None
    logging_s: float  # wall time spent in the writers


def build_config(
    env: Path,
    method: str,
    seed: int,
    *,
    score_all: bool = False,
    max_range_m: float | None = None,
    resolution_m: float | None = None,
    time_cap_s: float | None = None,
    weights: Path | None = None,
    device: str | None = None,
) -> RunConfig:
    """A RunConfig from CLI values; validation errors are InputError."""
    if not env.is_file():
        raise InputError(f"floor plan not found: {env}")
    config = RunConfig(env_path=str(env), method=method, seed=seed, score_all=score_all)
    if max_range_m is not None:
        config = dataclasses.replace(
            config, sensor=dataclasses.replace(config.sensor, max_range_m=max_range_m)
        )
    if resolution_m is not None:
        config = dataclasses.replace(
            config, mapping=dataclasses.replace(config.mapping, resolution_m=resolution_m)
        )
    if time_cap_s is not None:
        config = dataclasses.replace(
            config, planner=dataclasses.replace(config.planner, time_cap_s=time_cap_s)
        )
    if weights is not None or device is not None:
        pred = config.prediction
        config = dataclasses.replace(
            config,
            prediction=dataclasses.replace(
                pred,
                weights_path=str(weights) if weights is not None else pred.weights_path,
                device=device or pred.device,
            ),
        )
    return config


def load_predictor(config: RunConfig):  # type: ignore[no-untyped-def]
    """The shipped prediction model, when the run needs it (torch is imported only then)."""
    if not config.uses_prediction:
        return None
    import torch

    from explorer.prediction.infer import Predictor

    torch.set_num_threads(1)  # SPEC 9: one compute thread per run; sweeps use processes
    weights = Path(config.prediction.weights_path)
    if not weights.is_absolute() and not weights.exists():
        # The default names the shipped file relative to the repository root.
        weights = Path(__file__).resolve().parents[2] / weights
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


@app.command("run")
@handles_input_errors
def run_command(
    env: Annotated[Path, typer.Option(help="HouseExpo-format floor plan (JSON).")],
    out: Annotated[Path, typer.Option(help="Output folder for NAME.mcap and NAME.rrd.")],
    method: Annotated[str, typer.Option(help=f"Information metric: {', '.join(METHODS)}.")] = "I_m",
    seed: Annotated[int, typer.Option(help="Run seed (start pose, noise, sampling).")] = 0,
    score_all: Annotated[
        bool, typer.Option(help="Score every viewpoint with every metric the run can compute.")
    ] = False,
    rrd: Annotated[bool, typer.Option(help="Also write a Rerun recording.")] = True,
    name: Annotated[str, typer.Option(help="File stem of the log and the recording.")] = "run",
    overwrite: Annotated[bool, typer.Option(help="Replace a run already in --out.")] = False,
    max_range_m: Annotated[float | None, typer.Option(help="Sensor range (default 5 m).")] = None,
    resolution_m: Annotated[float | None, typer.Option(help="Map cell size (0.1 m).")] = None,
    time_cap_s: Annotated[float | None, typer.Option(help="Simulated-time cap (1200 s).")] = None,
    weights: Annotated[Path | None, typer.Option(help="Prediction model weights.")] = None,
    device: Annotated[str | None, typer.Option(help="torch device: cpu, cuda or auto.")] = None,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Explore one floor plan to the end and print the summary."""
    config = build_config(
        env,
        method,
        seed,
        score_all=score_all,
        max_range_m=max_range_m,
        resolution_m=resolution_m,
        time_cap_s=time_cap_s,
        weights=weights,
        device=device,
    )
    from explog.signals import Interrupted

    try:
        result = run_experiment(
            config, out, name=name, rrd=rrd, overwrite=overwrite, progress=progress
        )
    except Interrupted:  # a second signal: the log was still closed, as interrupted
        print(f"explog: interrupted; {out / (name + '.mcap')} closed", file=sys.stderr)
        raise typer.Exit(code=130) from None
    print(format_summary(result))
    if result.summary.status == "interrupted":  # SIGINT/SIGTERM: stopped cleanly, log closed
        raise typer.Exit(code=130)
