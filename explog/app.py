"""The typer application and the one place where bad input becomes exit code 2."""

from __future__ import annotations

import functools
import re
import signal
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from typer.core import TyperCommand

from explorer.errors import InputError


class LateOptionsCommand(TyperCommand):
    """A command whose options are parsed after click (``explog run``'s and the configuration
    flags of ``explog branch``, by tyro): shell completion offers them all the same.
    Subclasses set :attr:`late_options`."""

    @staticmethod
    def late_options() -> list[str]:
        return []

    def shell_complete(self, ctx: Any, incomplete: str) -> list[Any]:
        items = list(super().shell_complete(ctx, incomplete))
        if incomplete.startswith("-"):
            try:
                from typer._click.shell_completion import CompletionItem
            except ImportError:  # pragma: no cover (older typer)
                from click.shell_completion import CompletionItem  # type: ignore[assignment]
            seen = {item.value for item in items}
            items += [
                CompletionItem(o)
                for o in self.late_options()
                if o.startswith(incomplete) and o not in seen
            ]
        return items


class RunOptionsCommand(LateOptionsCommand):
    """``explog run``: every option is late."""

    @staticmethod
    def late_options() -> list[str]:
        from explog.runargs import run_option_names

        return run_option_names()


class ConfigOptionsCommand(LateOptionsCommand):
    """A command that also takes every configuration flag (``explog branch``)."""

    @staticmethod
    def late_options() -> list[str]:
        from explog.overrides import config_flags

        return config_flags()


GLOBAL_FLAGS = frozenset({"-q", "--quiet", "-v", "--verbose"})
"""The root options that may also come after the subcommand (``explog info -v LOG``)."""


def hoist_global_flags(argv: list[str], commands: set[str]) -> list[str]:
    """``argv`` with the root's ``-q``/``-v`` moved in front of the subcommand, where a user
    put them after it (as git and cargo accept). Tokens after ``--`` stay where they are."""
    at = next((k for k, t in enumerate(argv) if t in commands), None)
    if at is None:
        return argv
    head, tail, moved = argv[:at], list[str](), list[str]()
    for k, token in enumerate(argv[at:], start=at):
        if token == "--":
            tail += argv[k:]
            break
        (moved if token in GLOBAL_FLAGS else tail).append(token)
    return head + moved + tail


class _App(typer.Typer):
    """The console entry point: one exit-code rule for every command (README, "Exit codes").

    0 done on a complete log; 1 a check ran and failed; 2 bad input (a usage error too, in one
    stderr line instead of a box); 130 / 143 once SIGINT / SIGTERM was caught, whatever the
    command was doing (an interrupt that surfaces inside a C extension as another error too).
    """

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from explog import signals

        try:  # typer >= 0.20 vendors click
            from typer._click.exceptions import ClickException
        except ImportError:  # pragma: no cover (older typer)
            from click.exceptions import ClickException  # type: ignore[assignment]

        kwargs["standalone_mode"] = False
        if not args and "args" not in kwargs:
            names = {c.name for c in self.registered_commands if c.name}
            names |= {g.name for g in self.registered_groups if g.name}
            kwargs["args"] = hoist_global_flags(sys.argv[1:], names)
        try:
            with signals.signals_raise():
                code = super().__call__(*args, **kwargs)
                sys.stdout.flush()  # here, where a closed pipe is caught, not at exit
        except (BrokenPipeError, ClosedPipe):
            code = _closed_pipe()
        except BaseException as exc:
            code = _exit_code(exc, ClickException)
        if signals.exit_code() is not None:
            code = signals.exit_code()
        sys.exit(code if isinstance(code, int) else 0)


class ClosedPipe(Exception):
    """stdout's reader went away. Not an OSError, which click would turn into exit code 1."""


def _closed_pipe() -> int:
    """The reader of stdout went away (``explog info LOG | head -1``): end quietly, as the
    shell's tools do (128 + SIGPIPE), with stdout pointed at /dev/null so that the
    interpreter's last flush cannot complain."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return 128 + int(signal.SIGPIPE)


def _exit_code(exc: BaseException, usage: type) -> int:
    from explog import signals

    if isinstance(exc, SystemExit) and signals.exit_code() is None:
        raise exc
    if isinstance(exc, usage) and signals.exit_code() is None:
        if type(exc).__name__ == "NoArgsIsHelpError":  # the help was printed
            return 0
        message = " ".join(exc.format_message().split())  # type: ignore[attr-defined]
        command = getattr(getattr(exc, "ctx", None), "command_path", None) or "explog"
        print(f"explog: error: {message} (see {command} --help)", file=sys.stderr)
        return 2
    if signals.exit_code() is None:
        raise exc
    name = signal.Signals(signals.received[0]).name
    print(f"explog: interrupted by {name}", file=sys.stderr)
    return signals.exit_code() or 130


app = _App(
    name="explog",
    help="Logging-centric reproducibility toolkit for information-driven robot exploration.",
    no_args_is_help=True,
    # --install-completion / --show-completion (bash, zsh, fish, PowerShell), README "Commands".
    add_completion=True,
    pretty_exceptions_enable=False,
    # -h as well as --help, for every command (click passes it down to the subcommands).
    context_settings={"help_option_names": ["-h", "--help"]},
    # Help texts are plain text (paths like OUT/ENV/METHOD[/SETTINGS]); rich markup would
    # parse their brackets as tags and crash `--help` (typer >= 0.2x renders markup by default).
    rich_markup_mode=None,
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
    ctx: typer.Context,
    version: bool = typer.Option(
        False,
        "--version",
        is_eager=True,
        callback=_print_version,
        help="Print the version and git commit, then exit.",
    ),
    quiet: bool = typer.Option(
        False, "--quiet", "-q", help="Errors only on stderr (no progress, notes or warnings)."
    ),
    verbose: bool = typer.Option(
        False, "--verbose", "-v", help="More on stderr: the command's wall and CPU time."
    ),
) -> None:
    """Logging-centric reproducibility toolkit for information-driven robot exploration."""
    from explog import console

    if quiet and verbose:
        raise fail("pass either --quiet or --verbose, not both")
    level = console.QUIET if quiet else console.VERBOSE if verbose else console.NORMAL
    ctx.call_on_close(console.start(level))
    from explog.viewer import quiet_third_party_output

    quiet_third_party_output()


def fail(message: str) -> typer.Exit:
    """Print one line on stderr (control characters and raw bytes escaped) and return the
    exit to raise (code 2)."""
    from explorer.safe_io import printable

    one_line = re.sub(r"[ \t\r\n]+", " ", message).strip()
    print(f"explog: error: {printable(one_line, limit=2000)}", file=sys.stderr)
    return typer.Exit(code=2)


def _os_error_line(exc: OSError) -> str:
    where = exc.filename if exc.filename is not None else ""
    text = exc.strerror or str(exc) or type(exc).__name__
    return f"{where}: {text}" if where else text


def handles_input_errors(func: F) -> F:
    """The one error path of every command: InputError, a file that cannot be read or
    written (any OSError), input nested too deeply (RecursionError), input too large
    (MemoryError) and a library's ValueError on user input each become one escaped stderr
    line and exit code 2; SIGINT/SIGTERM one line and 130/143."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except InputError as exc:
            raise fail(str(exc)) from None
        except BrokenPipeError:
            raise ClosedPipe from None  # the reader of stdout went away: _App ends quietly
        except FileNotFoundError as exc:
            raise fail(f"file not found: {exc.filename or exc}") from None
        except OSError as exc:
            raise fail(_os_error_line(exc)) from None
        except RecursionError:
            raise fail("the input is nested too deeply to read") from None
        except MemoryError:
            raise fail("ran out of memory on this input; use a smaller one") from None
        except ValueError as exc:  # a library refusing a value the user passed
            raise fail(f"bad value ({type(exc).__name__}: {exc})") from None
        except KeyboardInterrupt as exc:  # typer would turn it into a silent exit 130
            signum = int(getattr(exc, "signum", signal.SIGINT))
            print(f"explog: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
            raise typer.Exit(code=128 + signum) from None

    return wrapper  # type: ignore[return-value]
