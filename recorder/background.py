"""``BackgroundRunWriter``: the same writer, run in a child interpreter, that loses no step.

Encoding MCAP and Rerun messages inline costs a run about a fifth of its wall time on env1;
in a child process on another core, the run pays only for pickling each record onto a pipe.
The child is a fresh ``python -m recorder.child`` (not a multiprocessing child, so it never
re-imports the caller's ``__main__``). It runs in its own session (a terminal's Ctrl-C or a
kill of the run's process group reaches the run, which decides when the log ends), ignores
SIGINT/SIGTERM, and always closes its RunWriter: on the parent's ``close()``, or on
end-of-file when the parent died, so a killed run still leaves a closed ``interrupted`` log.

Protocol (pipes): the parent sends pickled batches (``[RunStart]``, then the scans since the
last step followed by the step, and at the end the remaining scans) and ``None`` to finish;
the child prints one JSON line ``{"ready": true}`` once its files are open, ``{"ack": k}``
once batch k is written and flushed to the OS, and one final line (``ok`` + write times, or
``error``) after closing.

What a kill can cost (the parent keeps every batch until its ack):

- the parent waits for the ack of ``[RunStart]`` before it returns from that write, so no step
  is computed before the child confirmed an open, valid log;
- before sending a step it waits for the ack of the previous one: at most one step is ever in
  flight, so killing the child, the parent, or both loses at most that step;
- if the child dies (end-of-file or a broken pipe) or stops answering for
  ``ack_timeout_s`` (paused), the parent kills it, says so once on stderr, and takes over: it
  reads the steps the child flushed from its ``.partial``, writes them and the batches it
  kept into a fresh file through an inline RunWriter, renames that over the ``.partial`` and
  goes on writing inline.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import pickle
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

from explorer.errors import InputError
from explorer.records import Record, RunStart, ScanRecord, StepRecord
from recorder.writer import (
    DISCARD,
    RunWriter,
    missing_folders,
    partial_path,
    prepare_output,
)

# Room in the pipe for a few steps (a step is ~50-100 KB), so a burst never waits on the child.
PIPE_BYTES = 1 << 20
ACK_TIMEOUT_S = 60.0
"""How long the parent waits for one step's ack before it declares the child stuck."""
START_TIMEOUT_S = 300.0
"""How long it waits for the child's start (imports on a loaded machine take seconds)."""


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
        ack_timeout_s: float = ACK_TIMEOUT_S,
    ) -> None:
        # Bad output folders are refused here, in the caller's process, before any work.
        created = missing_folders(Path(out_dir))
        self.mcap_path, self.rrd_path = prepare_output(out_dir, name, rrd, overwrite=overwrite)
        self._out_dir, self._name, self._rrd = Path(out_dir), name, rrd
        self._ack_timeout_s = ack_timeout_s
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        # flush_every_steps > 1 would hold steps the parent has already dropped: always 1.
        del flush_every_steps
        # The folders made for this run: the child removes them again, if still empty, when
        # the parent dies (SIGKILL) before the run's start came.
        args = [str(Path(out_dir)), name, "1" if rrd else "0", "1", *map(str, created)]
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "recorder.child", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            start_new_session=True,
        )
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._stdin: IO[bytes] = self._proc.stdin
        with contextlib.suppress(OSError):  # not Linux, or above pipe-max-size: default size
            fcntl.fcntl(self._stdin.fileno(), getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
        self._stdout: IO[bytes] = self._proc.stdout
        self._buffer = b""
        self._scans: list[ScanRecord] = []
        self._start: RunStart | None = None
        self._kept: dict[int, list[Record]] = {}  # batch index -> records, until acked
        self._sent = 0
        self._acked = -1
        self._ready = False
        self._closed = False
        self._inline: RunWriter | None = None
        self.took_over = False
        """True once the child died and this process wrote the log itself."""
        self.mcap_s = 0.0
        self.rrd_s = 0.0

    # -- child replies ---------------------------------------------------------------------

    def _reply(self, timeout_s: float | None = None) -> dict[str, Any] | None:
        """The child's next JSON line; None if it is gone, ``{"timeout": True}`` if silent."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        fd = self._stdout.fileno()
        while b"\n" not in self._buffer:
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            readable, _, _ = select.select([fd], [], [], wait)
            if not readable:
                return {"timeout": True}
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return None
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        try:
            reply = json.loads(line)
        except ValueError:
            return None
        return reply if isinstance(reply, dict) else None

    def _await(self, batch: int) -> bool:
        """Wait until batch ``batch`` is acknowledged; False if the child failed instead."""
        while self._acked < batch:
            timeout_s = self._ack_timeout_s if self._ready else START_TIMEOUT_S
            reply = self._reply(max(timeout_s, self._ack_timeout_s))
            if reply is None or "timeout" in reply or "error" in reply:
                return False
            if "ready" in reply:
                self._ready = True
            elif "ack" in reply:
                self._acked = int(reply["ack"])
                for k in [k for k in self._kept if k <= self._acked]:
                    del self._kept[k]
        return True

    def wait_ready(self) -> None:
        """Block until the child has imported its libraries and opened both files."""
        if self._ready or self._closed or self._inline is not None:
            return
        reply = self._reply(max(START_TIMEOUT_S, self._ack_timeout_s))
        if reply is None or "ready" not in reply:
            self._take_over(reply)
            return
        self._ready = True

    # -- writing ---------------------------------------------------------------------------

    def write(self, record: Record) -> None:
        if self._inline is not None:
            self._inline.write(record)
            return
        if self._closed:
            raise ValueError("BackgroundRunWriter is closed")
        # Scans travel in one batch with the next step (the MCAP sink holds them until the
        # step anyway): one pickle per step, not per scan.
        if isinstance(record, ScanRecord):
            self._scans.append(record)
            return
        if isinstance(record, RunStart):
            self._start = record
        elif isinstance(record, StepRecord) and not self._await(self._sent - 1):
            self._take_over(None, pending=[*self._scans, record])
            self._scans = []
            return
        batch, self._scans = [*self._scans, record], []
        if not self._send(batch):
            return
        if isinstance(record, RunStart) and not self._await(0):
            self._take_over(None)

    def _send(self, batch: list[Record]) -> bool:
        index = self._sent
        self._kept[index] = batch
        self._sent += 1
        try:
            pickle.dump(batch, self._stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._stdin.flush()
        except (BrokenPipeError, ConnectionResetError, OSError):
            self._take_over(None)
            return False
        return True

    # -- the child died: this process finishes the log -------------------------------------

    def _take_over(self, reply: dict[str, Any] | None, pending: list[Record] | None = None) -> None:
        pending = pending or []
        if self._inline is not None:
            for record in pending:
                self._inline.write(record)
            return
        if self._proc.poll() is None:
            with contextlib.suppress(OSError):
                os.killpg(self._proc.pid, signal.SIGKILL)  # stuck (paused): stop it for good
            self._proc.wait()
        code = self._proc.returncode
        why = (reply or {}).get("error") or f"exit code {code}"
        with contextlib.suppress(OSError):
            self._stdin.close()
        print(
            f"explog: warning: the recorder process stopped ({why}); "
            "this process writes the log itself from the records it kept",
            file=sys.stderr,
        )
        self.took_over = True
        inline = RunWriter(self._out_dir, f"{self._name}.rebuild", self._rrd, overwrite=True)
        records = self._recovered()
        last_step = max((r.step for r in records if isinstance(r, StepRecord)), default=-1)
        last_scan_s = max(
            (r.sim_time_s for r in records if isinstance(r, ScanRecord)), default=-1.0
        )
        if self._start is not None:
            inline.write(self._start)
        for record in records:
            inline.write(record)
        for index in sorted(self._kept):
            batch = self._kept[index]
            steps = [r.step for r in batch if isinstance(r, StepRecord)]
            if steps and steps[-1] <= last_step:
                continue  # the child flushed it before dying, unacknowledged
            for record in batch:
                if isinstance(record, RunStart):
                    continue
                if isinstance(record, ScanRecord) and record.sim_time_s <= last_scan_s:
                    continue  # written with a summary the child flushed before dying
                inline.write(record)
        for record in pending:
            inline.write(record)
        self._kept.clear()
        inline.adopt_name(self.mcap_path, self.rrd_path)  # atomically over the child's .partial
        self._inline = inline

    def _recovered(self) -> list[Record]:
        """Scans and steps (no start, no summary) in the child's flushed ``.partial``."""
        from recorder.reader import read_log

        partial = partial_path(self.mcap_path)
        if self._acked < 0 or not partial.is_file():
            return []  # the child never confirmed its start: the parent holds everything
        try:
            log = read_log(partial)
        except (InputError, OSError):
            return []
        return [r for r in log.records() if isinstance(r, ScanRecord | StepRecord)]

    def _final_reply(self) -> dict[str, Any] | None:
        """The child's closing line (``ok`` or ``error``), skipping ready and acks."""
        while True:
            reply = self._reply(self._ack_timeout_s if self._ready else START_TIMEOUT_S)
            if reply is None or "timeout" in reply or "ok" in reply or "error" in reply:
                return reply
            if "ack" in reply:
                self._acked = int(reply["ack"])

    # -- closing ---------------------------------------------------------------------------

    def close(self, *, keep: bool = True) -> None:
        """Finish the log (interrupted status if no RunSummary came) and wait for the child;
        ``keep=False`` (the run failed): the child removes its partial files instead
        (:meth:`recorder.writer.RunWriter.close`)."""
        if self._closed:
            return
        self._closed = True
        if self._inline is None and self._scans and keep:
            self._send(list[Record](self._scans))
            self._scans = []
        if self._inline is None:
            try:
                pickle.dump(None if keep else DISCARD, self._stdin)
                self._stdin.close()
            except OSError:
                self._take_over(None)
        if self._inline is None:
            if not self._await(self._sent - 1):
                self._take_over(None)
        if self._inline is None:
            reply = self._final_reply()
            if reply is not None and "ok" in reply:
                self._proc.wait()
                self._stdout.close()
                self.mcap_s, self.rrd_s = float(reply["mcap_s"]), float(reply["rrd_s"])
                return
            if self._start is None:  # nothing was written: no log to finish
                self._proc.wait()
                self._stdout.close()
                if reply is not None and "error" in reply:
                    raise RuntimeError(f"recorder failed: {reply['error']}")
                return
            self._take_over(reply)
        assert self._inline is not None
        self._inline.close(keep=keep)
        self._stdout.close()
        self.mcap_s, self.rrd_s = self._inline.mcap_s, self._inline.rrd_s
