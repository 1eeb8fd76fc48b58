"""The typer application and the one place where bad input becomes exit code 2."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer

from explorer.errors import InputError

app = typer.Typer(
    name="explog",
    help="Logging-centric reproducibility toolkit for information-driven robot exploration.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

F = TypeVar("F", bound=Callable[..., Any])


def version_line() -> str:
    """``explog VERSION (commit COMMIT)``: the installed version and the source tree's commit."""
    from importlib import metadata

    from recorder.provenance import git_commit

    try:
        version = metadata.version("explog")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return f"explog {version} (commit {git_commit() or 'unknown'})"


def _print_version(value: bool) -> None:
    if value:
        print(version_line())
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        is_eager=True,
        callback=_print_version,
        help="Print the version and git commit, then exit.",
    ),
) -> None:
    """Logging-centric reproducibility toolkit for information-driven robot exploration."""


def fail(message: str) -> typer.Exit:
    """Print one line on stderr and return the exit to raise (code 2)."""
    print(f"explog: error: {message}", file=sys.stderr)
    return typer.Exit(code=2)


def handles_input_errors(func: F) -> F:
    """Turn InputError (and a missing file) into one stderr line and exit code 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except InputError as exc:
            raise fail(str(exc)) from None
        except FileNotFoundError as exc:
            raise fail(f"file not found: {exc.filename or exc}") from None

    return wrapper  # type: ignore[return-value]
