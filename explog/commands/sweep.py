"""``explog sweep``: many runs over any configuration field, resumable, then Table II."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from explog.app import app, handles_input_errors
from explorer.errors import InputError

if TYPE_CHECKING:
    from explog.sweep import SweepJob

MAX_SEEDS = 100_000
"""At most this many seeds in one sweep (counted before the list is built)."""


def parse_seeds(text: str) -> list[int]:
    """'0-2' -> [0, 1, 2]; '0,3,5' -> [0, 3, 5]; at most :data:`MAX_SEEDS` of them."""
    from explorer.validation import BOUNDS

    spans: list[tuple[int, int]] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-")
                spans.append((int(a), int(b)))
            else:
                spans.append((int(part), int(part)))
    except ValueError:
        raise InputError(f"--seeds must look like 0-9 or 0,3,5, got {text!r}") from None
    if not spans or min(a for a, _ in spans) < 0 or any(b < a for a, b in spans):
        raise InputError(f"--seeds must name non-negative seeds, low-high, got {text!r}")
    highest = int(BOUNDS["seed"][0])
    if max(b for _, b in spans) > highest:
        raise InputError(f"--seeds must be at most {highest}, got {text!r}")
    count = sum(b - a + 1 for a, b in spans)
    if count > MAX_SEEDS:
        raise InputError(f"--seeds names {count} seeds, at most {MAX_SEEDS} per sweep")
    return [s for a, b in spans for s in range(a, b + 1)]


def print_tables(jobs: list[SweepJob]) -> None:
    """Table II of the sweep's logs, one block per grid setting (pooling settings would mix
    setups, which the table refuses)."""
    from explog.summary import print_table

    groups: dict[tuple[tuple[str, str], ...], list[Path]] = {}
    for job in jobs:
        log = job.out_dir / "run.mcap"
        if log.is_file():
            groups.setdefault(job.settings, []).append(log)
    for k, (settings, logs) in enumerate(groups.items()):
        if k:
            print()
        if settings:
            print("settings: " + ", ".join(f"{name}={value}" for name, value in settings))
        print_table(logs)


def _report_line(job: SweepJob, result: dict[str, Any], progress: str) -> str:
    if "error" in result:
        return f"{progress} {job.label}: FAILED {result['error']}"
    return (
        f"{progress} {job.label}: {result['status']} {result['exploration_time_s']:.1f} s "
        f"coverage {result['coverage']:.4f}"
    )


@app.command("sweep")
@handles_input_errors
def sweep_command(
    plans: Annotated[
        list[Path] | None, typer.Argument(help="Floor plans (JSON); same as --env.")
    ] = None,
    env: Annotated[
        list[Path] | None, typer.Option("--env", help="Floor plan (JSON); repeat for several.")
    ] = None,
    out: Annotated[
        Path, typer.Option(help="Root folder: OUT/ENV/METHOD[/SETTINGS]/seedN/run.mcap.")
    ] = Path("runs/sweep"),
    methods: Annotated[str, typer.Option(help="Comma-separated methods.")] = "I_n,I_v,I_m",
    seeds: Annotated[str, typer.Option(help="Seeds (trials), e.g. 0-9 or 0,3,5.")] = "0-2",
    grid: Annotated[
        list[str] | None,
        typer.Option(
            help="FIELD=V1,V2,...: sweep any RunConfig field by dotted name, e.g. "
            "planner.distance_weight_per_m=0.05,0.1, or by its explog run option, e.g. "
            "planner.distance-weight-per-m=0.05,0.1; repeat for a full product."
        ),
    ] = None,
    config: Annotated[
        Path | None, typer.Option(help="TOML file of RunConfig fields: the base of every run.")
    ] = None,
    executor: Annotated[
        str, typer.Option(help="local (process pool), ray (Ray tasks) or inline (serial).")
    ] = "local",
    workers: Annotated[int, typer.Option(help="Worker processes (local Ray: its CPUs).")] = 2,
    address: Annotated[
        str | None,
        typer.Option(
            help="Ray cluster to join: HOST:PORT of its head (ray start --head --port PORT; "
            "6379 by default) or auto (the cluster started on this machine). ray://HOST:PORT "
            "(Ray Client) needs pip install 'ray[client]'."
        ),
    ] = None,
    reuse_stale: Annotated[
        bool,
        typer.Option(help="Keep finished runs whose source or weights hash changed (flagged)."),
    ] = False,
    score_all: Annotated[bool, typer.Option(help="Score with every metric.")] = False,
    rrd: Annotated[bool, typer.Option(help="Also write a Rerun recording per run.")] = False,
) -> None:
    """Run every (env, method, grid setting, seed) not already done, then print the table.

    A run is done when its log's configuration, package-source and weights hashes all match;
    otherwise it is redone (or kept and flagged with --reuse-stale).
    """
    from explog.checks import output_folder
    from explog.executors import EXECUTORS
    from explog.runargs import load_toml_config
    from explog.sweep import parse_grid, run_sweep, sweep_jobs, unpaired_note
    from explorer.config import RunConfig
    from explorer.validation import check_count

    if executor not in EXECUTORS:
        raise InputError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    check_count("--workers", workers, low=1)
    envs = [*(plans or []), *(env or [])]
    output_folder(out, inputs=[*envs, config])
    grid_spec = parse_grid(grid or [])
    base = None
    if config is not None:
        base = load_toml_config(config, base=RunConfig(env_path=""))
    jobs = sweep_jobs(
        envs,
        [m.strip() for m in methods.split(",")],
        parse_seeds(seeds),
        out,
        grid=grid_spec,
        base=base,
        score_all=score_all,
        rrd=rrd,
    )
    note = unpaired_note(grid_spec)
    if note:
        print(f"note: trial k is not paired across {note}", file=sys.stderr)

    def report(job: SweepJob, result: dict[str, Any], progress: str) -> None:
        print(_report_line(job, result, progress), file=sys.stderr)

    def say(text: str) -> None:
        print(text, file=sys.stderr)

    done = run_sweep(
        jobs,
        executor=executor,
        workers=workers,
        address=address,
        reuse_stale=reuse_stale,
        on_done=report,
        on_note=say,
    )
    for job, why in done.redone_stale:
        say(f"redone (stale: {why} changed): {job.label}")
    for job, why in done.kept_stale:
        say(f"STALE, kept (--reuse-stale; {why} changed): {job.label}")
    print(
        f"{len(done.ran)} runs done now, {len(done.already_done)} already done, "
        f"{len(done.kept_stale)} stale kept, {len(done.failed)} failed",
        file=sys.stderr,
    )
    for job, error in done.failed:
        say(f"failed: {job.label}: {error}")
    if len(done.failed) < len(jobs):
        print_tables(jobs)
    if done.failed:
        raise typer.Exit(code=1)
