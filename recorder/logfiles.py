"""Which log files a list of paths names: files as given, folders searched (the one rule).

Used by the CLI (``verify``, ``table``, ``analyze``, ...), the pytest plugin and the analysis
loaders, so that every command and :func:`analysis.load_runs` see the same logs in the same
order. In ``recorder`` because it owns the log file names (``NAME.mcap``, and a killed
writer's ``NAME.mcap.partial``: see :mod:`recorder.writer`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from explorer.errors import InputError

LOG_PATTERNS = ("*.mcap", "*.mcap.partial")
"""What a folder is searched for, recursively: finished logs and killed runs' partial logs."""

Source = Path | str | Iterable[Path | str]
"""One path, or several."""


def find_logs(source: Source) -> list[Path]:
    """Every log the paths name, in argument order, each once.

    A file is taken as given (whatever its name: reading it says whether it is a log); a
    folder contributes every ``*.mcap`` and ``*.mcap.partial`` under it (recursively), sorted.
    A missing path or a folder without logs is an InputError (exit 2 on the command line);
    an empty list of paths gives an empty list.
    """
    items = [source] if isinstance(source, str | Path) else list(source)
    out: dict[Path, None] = {}
    for raw in items:
        path = Path(raw)
        if path.is_file():
            out.setdefault(path, None)
        elif path.is_dir() and (path / "metadata.yaml").is_file():
            from recorder.ros2_storage import not_a_log

            raise not_a_log(path)  # a ROS 2 bag folder, named as such
        elif path.is_dir():
            found = sorted({p for pattern in LOG_PATTERNS for p in path.rglob(pattern)})
            found = [p for p in found if p.is_file()]
            if not found:
                raise InputError(f"{path}: no *.mcap logs under this folder")
            for p in found:
                out.setdefault(p, None)
        else:
            raise InputError(f"{path}: no such log file or folder")
    return list(out)
