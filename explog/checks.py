"""Checks of a command's arguments that must pass before any work starts."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from explorer.errors import InputError
from explorer.safe_io import printable


def output_folder(
    path: Path, flag: str = "--out", *, inputs: Iterable[Path | str | None] = ()
) -> None:
    """Refuse (one line) an output folder that is or contains one of the command's
    ``inputs``, the working directory, the home directory or a filesystem root (the one rule:
    :func:`recorder.outputs.check_out`), that is a file, lies below a file, or cannot be
    created or written; nothing is created here."""
    from recorder.outputs import check_out

    check_out(path, inputs=inputs, flag=flag)
    shown = printable(str(path))
    try:
        if path.exists() and not path.is_dir():
            raise InputError(f"{flag} {shown} is a file; pass a folder")
        probe = path
        while not probe.exists():
            if probe.parent == probe:
                break
            probe = probe.parent
        if probe.exists() and not probe.is_dir():
            raise InputError(f"{flag} {shown}: {printable(str(probe))} is a file, not a folder")
        if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
            raise InputError(f"{flag} {shown}: {printable(str(probe))} is not writable")
    except OSError as exc:
        raise InputError(f"{flag} {shown}: {exc.strerror or exc}") from None


def log_argument(path: Path) -> None:
    """A log named directly (not a folder) must read as one: refuse it in one line if not."""
    if path.is_file():
        from recorder import read_log

        read_log(path)
