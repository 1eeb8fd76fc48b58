"""SIGINT and SIGTERM as an exception on the main thread, so ``finally`` blocks close the logs.

By default SIGTERM kills the process without running ``finally``; inside
:func:`interrupts_as_exception` both signals raise :class:`Interrupted` (a KeyboardInterrupt)
at the point the main thread is executing. Only the first signal raises: later ones are
ignored while the block (and the cleanup inside it) runs, so a second Ctrl-C cannot cut a
log's close in half. The previous handlers come back when the block exits.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


class Interrupted(KeyboardInterrupt):
    """Raised by the first SIGINT/SIGTERM inside :func:`interrupts_as_exception`."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def interrupts_as_exception() -> Iterator[None]:
    """Turn SIGINT/SIGTERM into :class:`Interrupted` for the duration of the block.

    Off the main thread (where Python cannot install handlers) this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = False

    def handler(signum: int, frame: FrameType | None) -> None:
        nonlocal fired
        if fired:
            return
        fired = True
        raise Interrupted(signum)

    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
