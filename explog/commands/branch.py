"""``explog branch LOG --at-step K --out DIR``: continue a logged run from one of its decisions
with another method or settings (explog/branch.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from explog.app import ConfigOptionsCommand, app, handles_input_errors
from explorer.errors import InputError


@app.command(
    "branch",
    cls=ConfigOptionsCommand,
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
)
@handles_input_errors
def branch_command(
    ctx: typer.Context,
    log: Annotated[Path, typer.Argument(help="The parent run's explog MCAP log.")],
    at_step: Annotated[int, typer.Option(help="The decision to branch at (0-based).")],
    out: Annotated[Path, typer.Option(help="Folder for the branch's run.mcap (+ run.rrd).")],
    method: Annotated[
        str | None, typer.Option(help="Metric that decides from the step on (default: the run's).")
    ] = None,
    mode: Annotated[
        str,
        typer.Option(
            help="takeover: the new settings from the step on; swap: for that decision only, "
            "then the run's own."
        ),
    ] = "takeover",
    score_all: Annotated[
        bool, typer.Option(help="Score every metric at every step (not inherited).")
    ] = False,
    replicates: Annotated[
        int,
        typer.Option(
            help="0: the exact branch. R > 0: R branches OUT/r0..r{R-1} whose random streams "
            "are reseeded at the step with SeedSequence(seed, spawn_key=(K, r))."
        ),
    ] = 0,
    allow_version_mismatch: Annotated[
        bool,
        typer.Option(help="Branch a log of another code version or platform (approximate)."),
    ] = False,
    weights: Annotated[
        Path | None, typer.Option(help="Prediction weights instead of the path the log names.")
    ] = None,
    rrd: Annotated[bool, typer.Option(help="Also write the Rerun recording.")] = True,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing run in OUT.")] = False,
) -> None:
    """Restore the state at the start of decision K (re-simulating the logged prefix, checked
    message by message against the log) and continue with the given method or settings.

    Further options are RunConfig fields as in explog run (--planner.distance-weight-per-m 0.1);
    env_path, seed, mapping.*, robot.* and sensor.* are refused. Exit 0 done; 2 bad input;
    130/143 interrupted (the branch's log then says interrupted).
    """
    from explog.branch import CHECKED_ELSEWHERE, run_branch
    from explog.overrides import split_config_options
    from recorder import read_log
    from recorder.outputs import check_out

    check_out(out, inputs=[log, weights])

    split = split_config_options(list(ctx.args))
    if split.rest:
        raise InputError(f"unknown option or field {split.rest[0]!r} (see explog run --help)")
    values = dict(split.values)
    if "method" in values:
        method = method or str(values.pop("method"))
    if "score_all" in values:
        score_all = bool(values.pop("score_all"))
    from explorer.validation import check_count

    check_count("--replicates", replicates)
    parent = read_log(log)
    targets = [(out, None)] if replicates == 0 else [(out / f"r{r}", r) for r in range(replicates)]
    for folder, replicate in targets:
        result = run_branch(
            log,
            at_step=at_step,
            out_dir=folder,
            method=method,
            values=values,
            score_all=score_all,
            mode=mode,  # type: ignore[arg-type]
            replicate=replicate,
            allow_version_mismatch=allow_version_mismatch,
            rrd=rrd,
            overwrite=overwrite,
            weights=weights,
            log=parent,
        )
        label = (
            f"exact, {CHECKED_ELSEWHERE}"
            if result.exact and result.checked_elsewhere
            else "exact"
            if result.exact
            else "unchecked"
            if result.status == "interrupted"
            else "approximate"
        )
        print(
            f"wrote {result.mcap_path} ({result.status}, {label}; branch of {log} at decision "
            f"{at_step}, {mode}; changed: {result.changed}; {result.wall_time_s:.1f} s)"
        )
        if result.prefix_note:
            print(f"note: {result.prefix_note}")
