"""Where explog may write, and outputs that replace, never erase (docs/method.md section 9.4).

The one rule every command's ``--out`` goes through, :func:`check_out`: an output path that
is or contains one of the command's inputs (the parent log, the bag, the plan, the runs it
reads), the working directory, the home directory or a filesystem root is refused in one
line (InputError), before any work.

Outputs that are a folder of their own (a ROS 2 bag) are built in a fresh hidden sibling,
:class:`StagedFolder`, and put in place only when complete. ``overwrite`` replaces an
existing folder only if every entry in it is a file explog writes there (``owned``); the old
folder is moved aside, the new one renamed in, then the old one's own files are removed (never
a tree: whatever else appeared meanwhile stays). On any failure the old folder is untouched.
Outputs that are named files in a folder the user owns (a run's ``NAME.mcap``/``NAME.rrd``,
report files) are replaced file by file by their writers; nothing else in the folder is
touched. Resumable roots (sweeps, counterfactuals, data sets) are never deleted.

In ``recorder`` (which imports only explorer's errors here) so that the exporters and every
package above may use it.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Collection, Iterable
from pathlib import Path
from types import TracebackType

from explorer.errors import InputError

STAGE_MARK = ".partial-"
"""Part of a staged folder's name (``.NAME.partial-XXXXXXXX``): a killed export's leftover."""


def _resolved(path: Path) -> Path:
    try:
        return Path(path).expanduser().resolve()
    except (OSError, RuntimeError):  # a link loop: compare the absolute path instead
        return Path(os.path.abspath(path))


def _special(target: Path) -> str | None:
    """What makes ``target`` (resolved) a folder explog never writes into as an output."""
    if target == _resolved(Path.cwd()):
        return "the working directory"
    home = os.environ.get("HOME") or os.path.expanduser("~")
    if home and home not in ("/", "~") and target == _resolved(Path(home)):
        return "the home directory"
    if target == target.parent or (target.is_dir() and os.path.ismount(target)):
        return "a filesystem root"
    return None


def check_out(
    out: Path | str,
    *,
    inputs: Iterable[Path | str | None] = (),
    flag: str = "--out",
    also: Iterable[Path | str] = (),
) -> Path:
    """``out`` as a Path, or InputError (one line) when it is or contains one of ``inputs``
    (None entries are skipped), or is the working directory, the home directory or a
    filesystem root. ``also``: further files the output writes (a map's ``.pgm``), checked
    against the inputs the same way."""
    out = Path(out)
    target = _resolved(out)
    what = _special(target)
    if what is not None:
        raise InputError(f"{flag} {out} is {what}; choose a folder of its own")
    written = [target, *(_resolved(Path(p)) for p in also)]
    for given in inputs:
        if given is None:
            continue
        source = _resolved(Path(given))
        for path in written:
            if path == source:
                raise InputError(
                    f"{flag} {out} would replace the input {given}; choose another {flag}"
                )
            if path in source.parents:
                raise InputError(f"{flag} {out} contains the input {given}; choose another {flag}")
    return out


def foreign_entries(folder: Path, owned: Collection[str]) -> list[str]:
    """The entries of ``folder`` that are not regular files named in ``owned`` (links and
    folders included): what explog did not write there."""
    out = []
    for entry in sorted(os.scandir(folder), key=lambda e: e.name):
        if entry.name not in owned or not entry.is_file(follow_symlinks=False):
            out.append(entry.name)
    return out


def check_replaceable(out: Path, owned: Collection[str], *, overwrite: bool) -> None:
    """Refuse (InputError) an existing ``out`` unless ``overwrite`` and it holds only
    ``owned`` files; a missing ``out`` passes."""
    if not os.path.lexists(out):
        return
    if out.is_symlink() or not out.is_dir():
        raise InputError(f"{out} exists and is not a folder; choose another --out")
    if not overwrite:
        raise InputError(f"{out} already exists; pass --overwrite to replace it")
    foreign = foreign_entries(out, owned)
    if foreign:
        more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
        raise InputError(
            f"{out} holds {foreign[0]!r}{more}, which explog did not write there; nothing was "
            "replaced (move it away or choose another --out)"
        )


def missing_folders(path: Path) -> list[Path]:
    """``path`` and its ancestors that do not exist yet, deepest first (what an output would
    create, and what a failed one removes again if it left them empty)."""
    path = Path(os.path.abspath(path))
    return [p for p in (path, *path.parents) if not p.exists()]


def remove_empty(folders: list[Path]) -> None:
    """Remove each folder (deepest first) that is empty; keep any that holds something."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return


class StagedFolder:
    """A new output folder ``out`` built at :attr:`path` (``.NAME.partial-XXXX/NAME`` beside
    ``out``, not yet created: the writer makes it) and put in place by :meth:`commit`.

    Construction checks ``out`` (:func:`check_out` with ``inputs``, then
    :func:`check_replaceable`) and creates the hidden sibling; :meth:`discard` removes it (and
    any parent folder it had to create, if still empty). As a context manager: commit on a
    clean exit, discard always.
    """

    def __init__(
        self,
        out: Path | str,
        *,
        owned: Collection[str],
        overwrite: bool,
        inputs: Iterable[Path | str | None] = (),
    ) -> None:
        self.out = check_out(out, inputs=inputs)
        self.owned = frozenset(owned)
        self.overwrite = overwrite
        check_replaceable(self.out, self.owned, overwrite=overwrite)
        self._created = missing_folders(self.out.parent)
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            remove_empty(self._created)
            raise InputError(f"cannot make {self.out.parent}: {exc.strerror or exc}") from None
        while True:
            folder = self.out.with_name(f".{self.out.name}{STAGE_MARK}{secrets.token_hex(4)}")
            try:
                folder.mkdir()
            except FileExistsError:  # pragma: no cover (2**32 names)
                continue
            except OSError as exc:
                remove_empty(self._created)
                raise InputError(
                    f"cannot write into {self.out.parent}: {exc.strerror or exc}"
                ) from None
            break
        self.folder = folder
        """The hidden sibling (explog's own: removed whole by :meth:`discard`)."""
        self.path = folder / self.out.name
        """Where the new output is built (same name as ``out``, so names derived from it
        match)."""
        self._done = False

    def commit(self) -> Path:
        """Put the complete output in place: old ``out`` (if any, checked again) moved aside,
        the new one renamed in, the old one's own files removed. Returns ``out``."""
        if self._done:
            return self.out
        if not self.path.is_dir():
            raise RuntimeError(f"nothing was built at {self.path}")
        out = self.out
        old: Path | None = None
        if os.path.lexists(out):
            check_replaceable(out, self.owned, overwrite=self.overwrite)  # changed meanwhile?
            old = self.folder / f"{out.name}.old"
            os.rename(out, old)
        try:
            os.rename(self.path, out)
        except BaseException:
            if old is not None:
                os.rename(old, out)
            raise
        self._done = True
        if old is not None:
            try:
                for name in self.owned:
                    with_name = old / name
                    if with_name.is_file() and not with_name.is_symlink():
                        with_name.unlink()
                old.rmdir()
            except OSError:  # something appeared in it meanwhile: keep it, beside out
                os.rename(old, out.with_name(f"{out.name}.old-{secrets.token_hex(4)}"))
        self.discard()
        return out

    def discard(self) -> None:
        """Remove the hidden sibling (explog's own) and the parent folders made for it."""
        shutil.rmtree(self.folder, ignore_errors=True)
        if not self._done:
            remove_empty(self._created)

    def __enter__(self) -> Path:
        return self.path

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            if exc_type is None:
                self.commit()
        finally:
            self.discard()
