"""Progress on stderr: a tqdm bar on a terminal, plain lines otherwise (analysis, dataset builds,
training, evaluation).

Off a terminal (a log file, CI) a redrawn bar would write carriage returns and escape codes
into the file; there a line ``DESC: K/N UNIT`` is printed at most every ``every_s`` seconds
and once at the end.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class _Lines:
    def __init__(
        self, total: int, desc: str, unit: str, stream: TextIO, every_s: float, initial: int
    ) -> None:
        self.total, self.desc, self.unit, self.stream = total, desc, unit, stream
        self.every_s = every_s
        self.n = initial
        self.postfix = ""
        self._last = time.monotonic()

    def set_postfix(self, **values: Any) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self._last >= self.every_s and self.n < self.total:
            self._line()
            self._last = now

    def _line(self) -> None:
        tail = f" ({self.postfix})" if self.postfix else ""
        self.stream.write(f"{self.desc}: {self.n}/{self.total} {self.unit}{tail}\n")
        self.stream.flush()

    def close(self) -> None:
        self._line()


class _Silent:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **values: Any) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(
    total: int,
    *,
    desc: str,
    unit: str,
    stream: TextIO | None = None,
    every_s: float = 10.0,
    initial: int = 0,
    enabled: bool = True,
) -> Any:
    """An object with ``update(n)``, ``set_postfix(**kw)`` and ``close()``: tqdm on a terminal,
    plain lines else, nothing when ``enabled`` is false."""
    if not enabled:
        return _Silent()
    out = stream if stream is not None else sys.stderr
    if getattr(out, "isatty", lambda: False)():
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, file=out, initial=initial)
    return _Lines(total, desc, unit, out, every_s, initial)
