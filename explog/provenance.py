"""What a run's result depends on, as hashes: configuration, package sources, weights.

A sweep treats a run as done only when all three match the finished log's record (see
:mod:`explog.sweep`), so that a change to the planner, or new weights, redoes the runs it
affects, while a commit that touches only docs or tests does not:

- ``config_sha256``: sha256 over the canonical JSON of the resolved RunConfig;
- ``source_sha256``: sha256 over the ``.py`` files of the installed ``explorer``, ``recorder``,
  ``analysis`` and ``explog`` packages (relative path and bytes of each, in path order);
  docs, tests, data and other files do not count;
- ``weights_sha256``: sha256 of the weights file, for runs that use the network ("" otherwise).

Beside them, ``weights_pin`` (runs that loaded weights) says what the weights' bytes were
checked against when they loaded: ``shipped`` (the sha256 the package pins for a shipped file),
``sidecar`` (the ``.sha256`` file beside it) or ``unpinned`` (nothing: a user's own file).

``git_commit`` is recorded beside them for people; it does not key anything (a docs commit
changes it).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
from pathlib import Path

from explorer.config import RunConfig
from explorer.io import sha256_file

SOURCE_PACKAGES = ("explorer", "recorder", "analysis", "explog")
KEYS = ("config_sha256", "source_sha256", "weights_sha256")
"""The fields that decide whether a finished run is still valid."""


def package_dirs() -> tuple[Path, ...]:
    """The folders the four packages are imported from (the installed or shadowing copy)."""
    out = []
    for name in SOURCE_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise RuntimeError(f"package {name} is not importable")
        out.append(Path(next(iter(spec.submodule_search_locations))).resolve())
    return tuple(out)


def config_sha256(config: RunConfig) -> str:
    text = json.dumps(config.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def source_sha256(roots: tuple[Path, ...] | None = None) -> str:
    """sha256 over the ``.py`` files under ``roots`` (default: :func:`package_dirs`).

    Each file contributes ``PACKAGE/relative/path`` and its bytes, in sorted order, so a
    renamed, added or removed module changes the hash as well as an edited one. The installed
    packages' hash is computed once per process (a worker pays a few milliseconds once): code
    does not change under a running process.
    """
    return _installed_source_sha256() if roots is None else _source_sha256(roots)


@functools.cache
def _installed_source_sha256() -> str:
    return _source_sha256(package_dirs())


def _source_sha256(roots: tuple[Path, ...]) -> str:
    h = hashlib.sha256()
    for root in roots:
        files = sorted(
            p for p in root.rglob("*.py") if "__pycache__" not in p.relative_to(root).parts
        )
        for path in files:
            h.update(f"{root.name}/{path.relative_to(root).as_posix()}\0".encode())
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


@functools.cache
def _file_sha256(path: Path, size: int, mtime_ns: int) -> str:
    return sha256_file(path)


def weights_file_sha256(path: Path | None) -> str:
    """sha256 of a weights file (cached per path, size and mtime), "" for no file (a run
    without the network), "missing" when it is not there (the run itself reports that)."""
    if path is None:
        return ""
    path = path.resolve()
    try:
        st = path.stat()
    except OSError:
        return "missing"
    return _file_sha256(path, st.st_size, st.st_mtime_ns)


def run_provenance(
    config: RunConfig,
    *,
    weights_sha256: str,
    weights_pin: str = "",
    source_roots: tuple[Path, ...] | None = None,
) -> dict:
    """The hashes of :data:`KEYS` plus the git commit, for a log and a done-marker.

    ``weights_sha256`` comes from the run service (:mod:`explog.service`): the loaded
    predictor's hash for a run, the file's for a sweep's done check. ``weights_pin``: the
    loaded predictor's (module docstring); left out when "" (no weights loaded).
    """
    from recorder.provenance import git_commit

    out = {
        "config_sha256": config_sha256(config),
        "source_sha256": source_sha256(source_roots),
        "weights_sha256": weights_sha256,
        "git_commit": git_commit(),
    }
    if weights_pin:
        out["weights_pin"] = weights_pin
    return out


def stale_reason(recorded: dict, expected: dict) -> str:
    """ "" if every key of :data:`KEYS` matches, else which ones changed (``source, weights``)."""
    changed = [k.removesuffix("_sha256") for k in KEYS if recorded.get(k) != expected.get(k)]
    return ", ".join(changed)
