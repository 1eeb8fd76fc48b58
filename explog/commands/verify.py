"""``explog verify LOG``: recompute every logged metric value from the log alone."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, fail, handles_input_errors


@app.command("verify")
@handles_input_errors
def verify_command(
    log: Annotated[Path, typer.Argument(help="An explog MCAP log.")],
    tolerance: Annotated[float, typer.Option(help="Largest accepted difference.")] = 0.0,
) -> None:
    """Recompute all metric values of every step offline and compare with the logged ones."""
    from analysis.recompute import verify_table

    table = verify_table(log)
    print("| metric | steps | viewpoints | max abs diff | yaw mismatches |")
    print("|---|---|---|---|---|")
    for row in table.iter_rows(named=True):
        print(
            f"| {row['metric']} | {row['steps']} | {row['viewpoints']} | "
            f"{row['max_abs_diff']:.3g} | {row['yaw_mismatches']} |"
        )
    bad = table.filter((table["max_abs_diff"] > tolerance) | (table["yaw_mismatches"] > 0))
    if len(bad):
        raise fail(
            f"{log}: recomputed values differ from the logged ones for {bad['metric'].to_list()}"
        )
    print(f"ok: every logged value recomputed within {tolerance:g}")
