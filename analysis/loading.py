"""Find logs, read each once, keep its frames in a Parquet cache keyed by the file's content.

The public loaders (:func:`load_runs`, :func:`load_steps`, :func:`load_viewpoints`,
:func:`load_coverage`, and :func:`load_frames` for several at once) take a log, a folder
(searched recursively for ``*.mcap``) or a list of either. A log that cannot be read is
skipped with one warning line naming it; ``load_runs`` keeps it as a row with status
``corrupt`` and the reason, so that a report can say what it left out.

Cache: ``CACHE/v<CACHE_VERSION>/<sha256 of the log>/<frame>.parquet``. CACHE is, in order,
the ``cache_dir`` argument, ``$EXPLOG_CACHE_DIR``, or the user's cache directory
(``$XDG_CACHE_HOME/explog``, default ``~/.cache/explog``); pass a folder beside the logs to
keep them together. It is never under a ``datasets/`` folder (data only). Equal bytes give the
same entry wherever the file lies, so moving or copying logs costs nothing.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl

from analysis import frames as fr
from explorer.errors import InputError
from explorer.io import atomic_path, sha256_file
from recorder import LogData, read_log
from recorder.logfiles import Source, find_logs

CACHE_VERSION = "3"
"""Bump when a frame's schema or content changes: old entries are then ignored."""

KINDS = ("runs", "steps", "viewpoints", "coverage")
_SCHEMAS = {
    "runs": fr.RUN_SCHEMA,
    "steps": fr.STEP_SCHEMA,
    "viewpoints": fr.VIEWPOINT_SCHEMA,
    "coverage": fr.COVERAGE_SCHEMA,
}


@dataclass(frozen=True)
class Frames:
    """The frames of a set of logs (each empty with its schema when not asked for)."""

    runs: pl.DataFrame
    steps: pl.DataFrame
    viewpoints: pl.DataFrame
    coverage: pl.DataFrame


def warn(message: str) -> None:
    print(f"explog: warning: {message}", file=sys.stderr)


def default_cache_dir() -> Path:
    env = os.environ.get("EXPLOG_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "explog"


def check_cache_dir(path: Path) -> Path:
    """The cache folder, refused (InputError) if it lies under a ``datasets/`` folder."""
    if "datasets" in path.resolve().parts:
        raise InputError(
            f"cache folder {path} is under datasets/ (data only); pass another --cache-dir "
            "or set EXPLOG_CACHE_DIR"
        )
    return path


def _cached_schema(kind: str) -> dict[str, Any]:
    return {k: v for k, v in _SCHEMAS[kind].items() if k != "log"}


def _build(kind: str, log: LogData, sha: str) -> pl.DataFrame:
    if kind == "runs":
        schema = {k: v for k, v in fr.RUN_SCHEMA.items() if k != "log"}
        return pl.DataFrame([fr.run_row(log, sha256=sha)], schema=schema)
    if kind == "steps":
        return fr.steps_frame(log)
    if kind == "viewpoints":
        return fr.viewpoints_frame(log)
    return fr.coverage_frame(log)


def _write_parquet(frame: pl.DataFrame, out: Path) -> None:
    with atomic_path(out) as tmp:
        frame.write_parquet(tmp)


def _corrupt_row(path: Path, sha: str, problem: str) -> pl.DataFrame:
    row: dict[str, object] = {k: None for k in fr.RUN_SCHEMA}
    row.update(log=str(path), log_sha256=sha, status="corrupt", problem=problem)
    return pl.DataFrame([row], schema=fr.RUN_SCHEMA)


def _vanished(path: Path, seen: set[Path], on_warning: Callable[[str], None]) -> Path | None:
    """A listed log that is gone: the finished log to read instead, or None to skip it.

    A writer that finishes renames ``X.mcap.partial`` to ``X.mcap``: that one is read, unless
    it is listed too (then it is read in its turn). Any other log was removed: one warning.
    """
    if path.name.endswith(".mcap.partial"):
        done = path.with_suffix("")
        if done in seen:
            return None
        if done.is_file():
            seen.add(done)
            return done
    on_warning(f"skipped {path}: removed while the logs were being read")
    return None


def _frames_of(
    path: Path,
    wanted: tuple[str, ...],
    root: Path,
    use_cache: bool,
    on_warning: Callable[[str], None],
) -> dict[str, pl.DataFrame]:
    """The wanted frames of one log (cached by content), or its corrupt row only.

    FileNotFoundError (the log vanished after it was listed) is left to the caller.
    """
    sha = sha256_file(path)
    entry = root / f"v{CACHE_VERSION}" / sha
    got: dict[str, pl.DataFrame] = {}
    if use_cache:
        for kind in wanted:
            file = entry / f"{kind}.parquet"
            if file.is_file():
                cached = pl.read_parquet(file)
                # An entry of another schema (a version not bumped) is rebuilt, not used.
                if cached.schema == pl.Schema(_cached_schema(kind)):
                    got[kind] = cached
    missing = [k for k in wanted if k not in got]
    if missing:
        try:
            log = read_log(path)
        except FileNotFoundError:
            raise
        except Exception as exc:  # an unreadable log is reported, never fatal
            reason = str(exc).removeprefix(f"{path}: ") or type(exc).__name__
            on_warning(f"skipped {path}: {reason}")
            return {"runs": _corrupt_row(path, sha, reason)} if "runs" in wanted else {}
        for kind in missing:
            got[kind] = _build(kind, log, sha)
            if use_cache:
                _write_parquet(got[kind], entry / f"{kind}.parquet")
    return got


def load_frames(
    source: Source,
    kinds: Iterable[str] = KINDS,
    *,
    cache_dir: Path | str | None = None,
    use_cache: bool = True,
    progress: bool = False,
    on_warning: Callable[[str], None] = warn,
) -> Frames:
    """The asked-for frames of every log in ``source``, each log read at most once."""
    wanted = tuple(kinds)
    unknown = set(wanted) - set(KINDS)
    if unknown:
        raise ValueError(f"unknown frame kinds {sorted(unknown)}; choose from {KINDS}")
    paths = find_logs(source)
    root = check_cache_dir(Path(cache_dir) if cache_dir is not None else default_cache_dir())
    parts: dict[str, list[pl.DataFrame]] = {k: [] for k in KINDS}
    bar: Any = None
    if progress:
        from explorer.progress import progress_bar

        bar = progress_bar(len(paths), desc="loading logs", unit="log")
    seen = set(paths)
    for listed in paths:
        if bar is not None:
            bar.update(1)
        path: Path | None = listed
        while path is not None:
            try:
                got = _frames_of(path, wanted, root, use_cache, on_warning)
            except FileNotFoundError:  # gone since it was listed
                path = _vanished(path, seen, on_warning)
                continue
            for kind, frame in got.items():
                parts[kind].append(frame.with_columns(pl.lit(str(path)).alias("log")))
            path = None
    if bar is not None:
        bar.close()
    out = {}
    for kind in KINDS:
        schema = _SCHEMAS[kind]
        frames = [f.select(list(schema)) for f in parts[kind]]
        out[kind] = pl.concat(frames) if frames else pl.DataFrame(schema=schema)
    return Frames(**out)


def load_runs(
    source: Source,
    *,
    cache_dir: Path | str | None = None,
    use_cache: bool = True,
    progress: bool = False,
    on_warning: Callable[[str], None] = warn,
) -> pl.DataFrame:
    """One row per log (schema :data:`analysis.frames.RUN_SCHEMA`), unreadable ones included
    as status ``corrupt``. Options as :func:`load_frames`."""
    return load_frames(
        source,
        ["runs"],
        cache_dir=cache_dir,
        use_cache=use_cache,
        progress=progress,
        on_warning=on_warning,
    ).runs


def load_steps(
    source: Source,
    *,
    cache_dir: Path | str | None = None,
    use_cache: bool = True,
    progress: bool = False,
    on_warning: Callable[[str], None] = warn,
) -> pl.DataFrame:
    """One row per decision step of every readable log (:data:`analysis.frames.STEP_SCHEMA`)."""
    return load_frames(
        source,
        ["steps"],
        cache_dir=cache_dir,
        use_cache=use_cache,
        progress=progress,
        on_warning=on_warning,
    ).steps


def load_viewpoints(
    source: Source,
    *,
    cache_dir: Path | str | None = None,
    use_cache: bool = True,
    progress: bool = False,
    on_warning: Callable[[str], None] = warn,
) -> pl.DataFrame:
    """One row per viewpoint x metric (:data:`analysis.frames.VIEWPOINT_SCHEMA`)."""
    return load_frames(
        source,
        ["viewpoints"],
        cache_dir=cache_dir,
        use_cache=use_cache,
        progress=progress,
        on_warning=on_warning,
    ).viewpoints


def load_coverage(
    source: Source,
    *,
    cache_dir: Path | str | None = None,
    use_cache: bool = True,
    progress: bool = False,
    on_warning: Callable[[str], None] = warn,
) -> pl.DataFrame:
    """One row per scan of every readable log (:data:`analysis.frames.COVERAGE_SCHEMA`)."""
    return load_frames(
        source,
        ["coverage"],
        cache_dir=cache_dir,
        use_cache=use_cache,
        progress=progress,
        on_warning=on_warning,
    ).coverage
