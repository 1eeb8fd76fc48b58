"""``explog reproduce LOG``: re-simulate a run from its log and compare every message."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, handles_input_errors
from explorer.errors import InputError


@app.command("reproduce")
@handles_input_errors
def reproduce_command(
    log: Annotated[Path, typer.Argument(help="An explog MCAP log.")],
    mode: Annotated[
        str,
        typer.Option(
            help="exact (bit for bit), tolerance (floats within rtol 1e-6, atol 1e-9) or auto "
            "(exact on the log's platform, tolerance where the CPU or a numerical library "
            "version differs)."
        ),
    ] = "auto",
    weights: Annotated[
        Path | None,
        typer.Option(help="Prediction weights to use instead of the path the log names."),
    ] = None,
) -> None:
    """Run the log's configuration on its embedded plan again and compare every message but
    timing; names the first differing step and channel.

    Exit 0: reproduced; 1: a difference, or a log of an unfinished run (truncated or
    interrupted: its steps are compared, the result is partial); 2: bad input.
    """
    from explog.reproduce import reproduce_log

    if mode not in ("auto", "exact", "tolerance"):
        raise InputError(f"--mode must be auto, exact or tolerance, got {mode!r}")
    result = reproduce_log(log, mode=mode, weights=weights)  # type: ignore[arg-type]
    print(result.describe())
    if result.exit_code:
        raise typer.Exit(code=result.exit_code)
