"""Bounded readers for files a user hands over: regular files only, sizes capped, parsers
that cannot be made to recurse, expand or inflate without limit.

Every refusal is an :class:`explorer.errors.InputError` of one line naming the file.
"""

from __future__ import annotations

import json
import os
import stat
import zlib
from pathlib import Path
from typing import Any

from explorer.errors import InputError

MAX_TEXT_BYTES = 256 << 20
"""Largest text input read (a plan, a map YAML, a TOML configuration)."""
_NOT_REGULAR = " (only regular files are read: not a folder, FIFO or device)"
MAX_YAML_BYTES = 1 << 20
"""A map_server YAML file is a few lines; anything larger is not one."""


def printable(text: str, limit: int = 300) -> str:
    """``text`` with control characters and undecodable bytes escaped (one line), shortened."""
    out = text.encode("utf-8", "backslashreplace").decode("ascii", "backslashreplace")
    out = "".join(c if c.isprintable() else repr(c)[1:-1] for c in out)
    return out if len(out) <= limit else out[: limit - 3] + "..."


def regular_file(path: str | Path, what: str) -> Path:
    """``path`` if it names a regular file (following links); else InputError. A FIFO or a
    device would block or never end."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError(f"{what} {printable(str(p))} not found") from None
    except OSError as exc:
        raise InputError(f"{what} {printable(str(p))}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} {printable(str(p))} {kind_of(st.st_mode)}{_NOT_REGULAR}")
    return p


def kind_of(mode: int) -> str:
    """What a path that is not a regular file is, for a message: "is a directory" or "is not
    a regular file (a FIFO)", ... (``mode``: its ``st_mode``)."""
    if stat.S_ISDIR(mode):
        return "is a directory"
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return f"is not a regular file ({name})"
    return "is not a regular file (a device)"


def missing_file(path: str | Path, what: str) -> InputError:
    """The one-line error for a ``path`` that is not a regular file: not found, is a
    directory, is not a regular file."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return InputError(f"{what} {printable(str(p))} not found")
    except OSError as exc:
        return InputError(f"{what} {printable(str(p))}: {exc.strerror or exc}")
    return InputError(f"{what} {printable(str(p))} {kind_of(mode)}")


def read_bytes(path: str | Path, what: str, *, limit: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (opened without blocking, so a
    FIFO swapped in after the check is refused too)."""
    p = regular_file(path, what)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise InputError(f"{what} {printable(str(p))}: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{what} {printable(str(p))} {kind_of(st.st_mode)}{_NOT_REGULAR}")
        if st.st_size > limit:
            raise InputError(
                f"{what} {printable(str(p))} is {st.st_size} bytes, more than the {limit} read"
            )
        try:
            return f.read(limit + 1)[:limit]
        except OSError as exc:
            raise InputError(f"{what} {printable(str(p))}: {exc.strerror or exc}") from None


def read_text(path: str | Path, what: str, *, limit: int = MAX_TEXT_BYTES) -> str:
    """UTF-8 text of a regular file (see :func:`read_bytes`)."""
    data = read_bytes(path, what, limit=limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{what} {printable(str(path))}: not UTF-8 text") from None


MAX_NESTING = 64
"""Deepest nesting accepted in a JSON or YAML input (a plan, a map YAML file): theirs is a
few levels; a deeper one is refused by a linear scan before the parser recurses (a parser
refusing 20,000 levels by RecursionError took minutes)."""


def nesting_depth(text: str, *, yaml_blocks: bool = False) -> int:
    """An upper estimate of the nesting of ``text``: the deepest run of open ``[`` / ``{``
    outside quoted strings (and YAML comments), plus, with ``yaml_blocks``, the YAML block
    structure's (indentation levels and ``- `` entries of a line). Linear in the text."""
    deepest = 0
    flow = 0
    indents: list[int] = []
    for line in text.splitlines() if yaml_blocks else [text]:
        if yaml_blocks:
            body = line.lstrip(" ")
            if body and not body.startswith("#") and flow == 0:
                indent = len(line) - len(body)
                while indents and indents[-1] >= indent:
                    indents.pop()
                indents.append(indent)
                dashes = 0
                while body.startswith("- ") or body == "-":
                    dashes += 1
                    body = body[2:].lstrip(" ")
                deepest = max(deepest, len(indents) + dashes)
        quote = ""
        escaped = False
        for ch in line:
            if quote:
                if escaped:
                    escaped = False
                elif ch == "\\" and quote == '"':
                    escaped = True
                elif ch == quote:
                    quote = ""
            elif ch in "\"'":
                quote = ch
            elif ch == "#" and yaml_blocks:
                break
            elif ch in "[{":
                flow += 1
                deepest = max(deepest, flow + len(indents))
            elif ch in "]}":
                flow = max(0, flow - 1)
    return deepest


def _check_nesting(text: str, source: str, kind: str) -> None:
    depth = nesting_depth(text, yaml_blocks=kind == "YAML")
    if depth > MAX_NESTING:
        raise InputError(
            f"{source}: {kind} nested too deeply (about {depth} levels, at most {MAX_NESTING})"
        )


def json_loads(text: str, source: str) -> Any:
    """``json.loads`` whose nesting cannot exhaust the stack (RecursionError -> InputError);
    JSONDecodeError is left to the caller, which names what it expected."""
    _check_nesting(text, source, "JSON")
    try:
        return json.loads(text)
    except RecursionError:
        raise InputError(f"{source}: JSON nested too deeply") from None


def yaml_safe_load(text: str, source: str) -> Any:
    """``yaml.safe_load`` without aliases (a few bytes of aliases can expand to gigabytes:
    "billion laughs") and without unbounded nesting."""
    import yaml

    if len(text) > MAX_YAML_BYTES:
        raise InputError(f"{source}: {len(text)} bytes is too large for a map YAML file")
    _check_nesting(text, source, "YAML")
    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, yaml.AliasEvent):
                raise InputError(f"{source}: YAML aliases (*name) are not accepted here")
        return yaml.safe_load(text)
    except RecursionError:
        raise InputError(f"{source}: YAML nested too deeply") from None


def inflate(data: bytes, max_bytes: int, source: str) -> bytes:
    """zlib-decompress at most ``max_bytes`` (what the declared size needs); more is refused
    before it is allocated."""
    try:
        out = zlib.decompressobj().decompress(data, max_bytes + 1)
    except zlib.error as exc:
        raise InputError(f"{source}: the compressed data does not inflate ({exc})") from None
    if len(out) > max_bytes:
        raise InputError(f"{source}: the compressed data inflates beyond {max_bytes} bytes")
    return out
