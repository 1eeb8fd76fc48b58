"""Progress of one run on stderr: decision steps and coverage first, the time cap second.

The bar fills with the coverage (the fraction of free cells seen), which is what a run works
towards: it ends when nothing is left to explore, usually long before ``planner.time_cap_s``,
so a bar of the time cap stayed nearly empty. Simulated time is shown against the cap as a
secondary figure. On a terminal one line is redrawn in place (at most ten times a second);
otherwise, e.g. redirected to a file, a plain line is printed every ``every_s`` seconds of wall
time and once at the end, with no carriage returns and no escape codes. Wall time appears only
here, never in the logs.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from explorer.records import RunSummary, ScanRecord, StepRecord

_BAR = 20
_REDRAW_S = 0.1


class RunProgress:
    """Feed it every record of a run (:meth:`update`), then :meth:`close`."""

    def __init__(
        self,
        method: str,
        time_cap_s: float,
        *,
        stream: TextIO | None = None,
        terminal: bool | None = None,
        every_s: float = 10.0,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self._stream = stream if stream is not None else sys.stderr
        self._terminal = self._stream.isatty() if terminal is None else terminal
        self._method = method
        self._cap_s = float(time_cap_s)
        self._every_s = float(every_s)
        self._now = clock
        self._t0 = self._now()
        self._last_out = -float("inf")
        self._steps = 0
        self._sim_s = 0.0
        self._coverage = 0.0
        self._status = ""
        self._width = 0
        self._written: tuple[object, ...] | None = None  # the state of the last plain line

    def line(self) -> str:
        """The current progress as one line of text (no newline)."""
        frac = min(self._sim_s / self._cap_s, 1.0) if self._cap_s > 0 else 0.0
        text = (
            f"step {self._steps}, coverage {self._coverage:.3f}, "
            f"sim {self._sim_s:.1f} s ({100 * frac:.0f}% of the {self._cap_s:.0f} s cap), "
            f"wall {self._now() - self._t0:.0f} s"
        )
        if self._status:
            text += f", {self._status}"
        if self._terminal:
            filled = round(min(max(self._coverage, 0.0), 1.0) * _BAR)
            return f"{self._method} [{'#' * filled}{'.' * (_BAR - filled)}] {text}"
        return f"{self._method}: {text}"

    def update(self, record: object) -> None:
        if isinstance(record, StepRecord):
            self._steps = int(record.step) + 1
            self._sim_s, self._coverage = float(record.sim_time_s), float(record.coverage)
        elif isinstance(record, ScanRecord):
            self._sim_s, self._coverage = float(record.sim_time_s), float(record.coverage)
        elif isinstance(record, RunSummary):
            self._steps = int(record.decision_steps)
            self._sim_s = float(record.exploration_time_s)
            self._coverage = float(record.coverage)
            self._status = str(record.status)
        else:
            return
        now = self._now()
        if self._terminal and now - self._last_out >= _REDRAW_S:
            self._draw()
            self._last_out = now
        elif not self._terminal and now - self._last_out >= self._every_s:
            self._plain()
            self._last_out = now

    def _state(self) -> tuple[object, ...]:
        return (self._steps, self._sim_s, self._coverage, self._status)

    def _plain(self) -> None:
        """One plain line (off a terminal), unless it would repeat the last one's state."""
        if self._state() == self._written:
            return
        self._written = self._state()
        self._stream.write(self.line() + "\n")
        self._stream.flush()

    def _draw(self) -> None:
        text = self.line()
        pad = " " * max(self._width - len(text), 0)
        self._width = len(text)
        self._stream.write("\r" + text + pad)
        self._stream.flush()

    def close(self) -> None:
        """The final state, ending the line."""
        if self._terminal:
            self._draw()
            self._stream.write("\n")
        else:
            self._plain()
        self._stream.flush()
