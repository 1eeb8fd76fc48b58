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
