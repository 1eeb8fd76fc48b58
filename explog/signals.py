"""SIGINT and SIGTERM end a run cleanly, so its logs are always closed.

Inside :func:`stop_on_signals` the first signal sets a flag that the rollout polls at every
0.1 s tick (the run then ends with status ``interrupted`` and its writers close normally); a
second signal raises :class:`Interrupted` (a KeyboardInterrupt) on the main thread, whose
``finally`` blocks still close the writers. The previous handlers come back when the block
exits.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


class Interrupted(KeyboardInterrupt):
    """Raised by a second SIGINT/SIGTERM inside :func:`stop_on_signals`."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


SIGNALS = (signal.SIGINT, signal.SIGTERM)

received: list[int] = []
"""Every SIGINT/SIGTERM this process caught, in order: the CLI exits with 128 + the first."""


def exit_code() -> int | None:
    """128 + the first signal caught (130 after SIGINT, 143 after SIGTERM), None if none."""
    return 128 + received[0] if received else None


@contextmanager
def signals_raise() -> Iterator[None]:
    """Outside a run: SIGINT and SIGTERM raise :class:`Interrupted` (recorded in ``received``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        raise Interrupted(signum)

    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


class StopRequest:
    """Callable flag: True once SIGINT/SIGTERM arrived inside :func:`stop_on_signals`."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.hard_stop = True
        """While True, a second signal raises :class:`Interrupted`; cleanup sets it False."""

    def __call__(self) -> bool:
        return self.signum is not None


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """The first SIGINT/SIGTERM sets the flag; the run stops at its next tick, cleanly.

    Raising from a signal handler can land inside a C extension (numba loading a compiled
    function, the mcap library writing a record) and leave it half done; a flag that the
    rollout polls at every 0.1 s tick ends the run where nothing is in flight. A second
    signal raises :class:`Interrupted`, for a run stuck where the flag is not polled.
    """
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        if stop.signum is None:
            stop.signum = signum
        elif stop.hard_stop:
            raise Interrupted(signum)

    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield stop
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
