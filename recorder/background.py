"""``BackgroundRunWriter``: the same writer, run in a child process.

Encoding MCAP and Rerun messages costs a run about 20% of its wall time on env1 when done
inline; in a child process on another core, the run pays only for pickling each record onto
a pipe. The child ignores SIGINT/SIGTERM (the parent decides when the run ends) and always
closes its RunWriter: on the parent's ``close()``, or on end-of-file when the parent died,
so even a killed run leaves a closed log with an ``interrupted`` status.
"""

from __future__ import annotations

import multiprocessing
import signal
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from recorder.writer import Record, RunWriter, prepare_output


def _serve(conn: Connection, out_dir: Path, name: str, rrd: bool, flush_every_steps: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    reply: tuple[Any, ...]
    try:
        writer = RunWriter(out_dir, name, rrd, overwrite=True, flush_every_steps=flush_every_steps)
    except BaseException as exc:  # reported to the parent at close()
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready",))
    try:
        while True:
            try:
                record = conn.recv()
            except EOFError:  # the parent died: close what we have
                break
            if record is None:
                break
            writer.write(record)
        writer.close()
        reply = ("ok", writer.mcap_s, writer.rrd_s)
    except BaseException as exc:
        try:
            writer.close()
        finally:
            reply = ("error", f"{type(exc).__name__}: {exc}")
    try:
        conn.send(reply)
    except OSError:
        pass


class BackgroundRunWriter:
    """RunWriter's interface (write, close, mcap_path, rrd_path) with the work in a child."""

    def __init__(
        self,
        out_dir: Path,
        name: str = "run",
        rrd: bool = True,
        *,
        overwrite: bool = False,
        flush_every_steps: int = 1,
    ) -> None:
        # Bad output folders are refused here, in the caller's process, before any work.
        self.mcap_path, self.rrd_path = prepare_output(out_dir, name, rrd, overwrite=overwrite)
        context = multiprocessing.get_context("forkserver")
        self._conn, child = context.Pipe(duplex=True)
        self._proc = context.Process(
            target=_serve,
            args=(child, Path(out_dir), name, rrd, flush_every_steps),
            name=f"explog-recorder-{name}",
        )
        self._proc.start()
        child.close()
        self._closed = False
        self._ready = False
        self.mcap_s = 0.0
        self.rrd_s = 0.0

    def wait_ready(self) -> None:
        """Block until the child has imported its libraries and opened both files.

        Optional: records sent earlier simply wait in the pipe. Benchmarks call it to keep
        the one-off start-up apart from the per-record cost.
        """
        if self._ready or self._closed:
            return
        reply = self._conn.recv()
        if reply[0] != "ready":
            self._closed = True
            self._proc.join()
            raise RuntimeError(f"recorder failed: {reply[1]}")
        self._ready = True

    def write(self, record: Record) -> None:
        try:
            self._conn.send(record)
        except (BrokenPipeError, ConnectionResetError):
            self.close()  # raises the child's error
            raise RuntimeError("the recorder process stopped unexpectedly") from None

    def close(self) -> None:
        """Finish the log (interrupted status if no RunSummary came) and wait for the child."""
        if self._closed:
            return
        self._closed = True
        reply: tuple[Any, ...] = ("error", "the recorder process died")
        try:
            self._conn.send(None)
        except OSError:
            pass
        try:
            reply = self._conn.recv()
            if reply[0] == "ready":
                reply = self._conn.recv()
        except (EOFError, OSError):
            pass
        self._proc.join()
        self._conn.close()
        if reply[0] != "ok":
            raise RuntimeError(f"recorder failed: {reply[1]}")
        self.mcap_s, self.rrd_s = reply[1], reply[2]
