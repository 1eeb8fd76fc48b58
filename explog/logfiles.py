"""Which log files a list of command-line paths names: files as given, folders searched."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from explorer.errors import InputError

LOG_PATTERNS = ("*.mcap", "*.mcap.partial")
"""What a folder is searched for, recursively: finished logs and killed runs' partial logs."""


def find_logs(paths: Iterable[Path | str]) -> list[Path]:
    """Every log the paths name, in argument order, each once.

    A file is taken as given (whatever its name: reading it says whether it is a log); a
    folder contributes every ``*.mcap`` and ``*.mcap.partial`` under it, sorted. A missing
    path or a folder without logs is an InputError.
    """
    out: dict[Path, None] = {}
    for raw in paths:
        path = Path(raw)
        if path.is_file():
            out.setdefault(path, None)
        elif path.is_dir():
            found = sorted({p for pattern in LOG_PATTERNS for p in path.rglob(pattern)})
            found = [p for p in found if p.is_file()]
            if not found:
                raise InputError(f"{path}: no *.mcap logs under this folder")
            for p in found:
                out.setdefault(p, None)
        else:
            raise InputError(f"{path}: no such log file or folder")
    if not out:
        raise InputError("no logs given; pass log files or folders")
    return list(out)
