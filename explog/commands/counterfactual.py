"""``explog counterfactual LOG|DIR --out REPORT``: what single decisions cost, by branching."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, handles_input_errors


@app.command("counterfactual")
@handles_input_errors
def counterfactual_command(
    sources: Annotated[list[Path], typer.Argument(help="Parent logs, or folders of them.")],
    out: Annotated[Path, typer.Option(help="Report folder (tables, figure, branches/).")],
    steps: Annotated[
        str,
        typer.Option(
            help="all (every decision with a goal), or a comma-separated list of step indices K "
            "and cov>=C terms (the first decision at coverage C or more), e.g. "
            "cov>=0.9,cov>=0.95,cov>=0.99."
        ),
    ] = "all",
    methods: Annotated[str, typer.Option(help="Metrics to branch with, comma-separated.")] = (
        "I_n,PI_m"
    ),
    mode: Annotated[
        str, typer.Option(help="swap (metric M for decision K only) or takeover (M from K on).")
    ] = "swap",
    replicates: Annotated[
        int, typer.Option(help="Reseeded own-settings branches per decision: the noise floor.")
    ] = 0,
    executor: Annotated[str, typer.Option(help="local (process pool), ray or inline.")] = "local",
    workers: Annotated[int, typer.Option(help="Parallel branches.")] = 2,
    address: Annotated[str | None, typer.Option(help="Ray cluster address.")] = None,
) -> None:
    """Branch each parent at each chosen decision with each metric (explog branch), resumably
    through the sweep executors, and write REPORT/counterfactual.md, .csv, .tex and
    regret.png, .svg, .pdf:
    each decision's cost in seconds (branch minus parent) beside its noise floor."""
    from explog.checks import output_folder
    from explog.counterfactual import counterfactual

    output_folder(out, inputs=sources)  # the root is resumable: never deleted

    def note(text: str) -> None:
        print(f"explog: {text}", file=sys.stderr)

    rows, skipped = counterfactual(
        sources,
        out,
        steps=steps,
        methods=tuple(m.strip() for m in methods.split(",") if m.strip()),
        mode=mode,
        replicates=replicates,
        executor=executor,
        workers=workers,
        address=address,
        on_note=note,
    )
    print(
        f"wrote {out}/counterfactual.md, .csv, .tex and regret.png, .svg, .pdf: {len(rows)} "
        f"rows, {skipped} swap "
        "branch(es) skipped (the metric's choice was the run's own)"
    )
    failed = sum(1 for r in rows if r.status.startswith("error"))
    if failed:
        print(f"explog: {failed} branch(es) failed (see the table)", file=sys.stderr)
        raise typer.Exit(code=1)
