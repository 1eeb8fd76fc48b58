"""``explog sweep``: many runs, resumable, then Table II of what is there."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from explog.app import app, handles_input_errors
from explog.commands.run import build_config
from explog.sweep import SweepJob, run_sweep
from explorer.errors import InputError


def parse_seeds(text: str) -> list[int]:
    """'0-2' -> [0, 1, 2]; '0,3,5' -> [0, 3, 5]."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-")
                seeds.extend(range(int(a), int(b) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise InputError(f"--seeds must look like 0-9 or 0,3,5, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise InputError(f"--seeds must name non-negative seeds, got {text!r}")
    return seeds


def sweep_jobs(
    envs: list[Path], methods: list[str], seeds: list[int], out: Path, *, score_all: bool
) -> list[SweepJob]:
    jobs = []
    for env in envs:
        for method in methods:
            for seed in seeds:
                config = build_config(env, method, seed, score_all=score_all)
                jobs.append(SweepJob(config, out / env.stem / method / f"seed{seed}"))
    return jobs


def print_table(out: Path) -> None:
    from explog.commands.analyze import print_table as table

    table(out)


@app.command("sweep")
@handles_input_errors
def sweep_command(
    envs: Annotated[list[Path], typer.Argument(help="Floor plans (JSON).")],
    out: Annotated[Path, typer.Option(help="Root folder: OUT/ENV/METHOD/seedN/run.mcap.")],
    methods: Annotated[str, typer.Option(help="Comma-separated methods.")] = "I_n,I_v,I_m",
    seeds: Annotated[str, typer.Option(help="Seeds, e.g. 0-9 or 0,3,5.")] = "0-2",
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 2,
    score_all: Annotated[bool, typer.Option(help="Score with every metric.")] = False,
) -> None:
    """Run every (env, method, seed), skipping finished runs, then print the table."""
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    jobs = sweep_jobs(envs, methods.split(","), parse_seeds(seeds), out, score_all=score_all)

    def report(job: SweepJob, marker: dict[str, Any]) -> None:
        c = job.config
        print(
            f"{Path(c.env_path).stem} {c.method} seed {c.seed}: {marker['status']} "
            f"{marker['exploration_time_s']:.1f} s coverage {marker['coverage']:.4f}",
            file=sys.stderr,
        )

    ran = run_sweep(jobs, workers=workers, on_done=report)
    print(f"{len(ran)} runs done now, {len(jobs) - len(ran)} already done", file=sys.stderr)
    print_table(out)
