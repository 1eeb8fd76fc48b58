"""``BackgroundRunWriter``: the same writer, run in a child interpreter.

Encoding MCAP and Rerun messages inline costs a run about a fifth of its wall time on env1;
in a child process on another core, the run pays only for pickling each record onto a pipe.
The child is a fresh ``python -m recorder.child`` (not a multiprocessing child, so it
never re-imports the caller's ``__main__``, and works from scripts and notebooks alike). It
runs in its own session, ignores SIGINT/SIGTERM (the parent decides when the run ends), and
always closes its RunWriter: on the parent's ``close()``, or on end-of-file when the parent
died, so even a killed run leaves a closed log with an ``interrupted`` status.

Protocol: the parent writes pickled lists of records (the scans since the last step, then
the step) to the child's stdin and ``None`` at the end;
the child prints one JSON line ``{"ready": true}`` once its files are open and one JSON line
with the result (``ok`` + its write times, or ``error``) after closing them.
"""

from __future__ import annotations

import fcntl
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import IO, Any

from explorer.records import Record, ScanRecord
from recorder.writer import prepare_output

# Room in the pipe for a few steps (a step is ~50-100 KB), so a burst never waits on the child.
PIPE_BYTES = 1 << 20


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
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        args = [str(Path(out_dir)), name, "1" if rrd else "0", str(flush_every_steps)]
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "recorder.child", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            start_new_session=True,  # terminal signals go to the run, not to its recorder
        )
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._stdin: IO[bytes] = self._proc.stdin
        try:
            fcntl.fcntl(self._stdin.fileno(), getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
        except OSError:  # not Linux, or above /proc/sys/fs/pipe-max-size: default size
            pass
        self._stdout: IO[bytes] = self._proc.stdout
        self._scans: list[ScanRecord] = []
        self._closed = False
        self._ready = False
        self.mcap_s = 0.0
        self.rrd_s = 0.0

    def _reply(self) -> dict[str, Any]:
        line = self._stdout.readline()
        if not line:
            return {"error": f"the recorder process exited with code {self._proc.wait()}"}
        reply: dict[str, Any] = json.loads(line)
        return reply

    def wait_ready(self) -> None:
        """Block until the child has imported its libraries and opened both files.

        Optional: records sent earlier wait in the pipe. Benchmarks call it to keep the
        one-off start-up apart from the per-record cost.
        """
        if self._ready or self._closed:
            return
        reply = self._reply()
        if "ready" not in reply:
            self._closed = True
            self._proc.wait()
            raise RuntimeError(f"recorder failed: {reply.get('error')}")
        self._ready = True

    def write(self, record: Record) -> None:
        # Scans travel in one batch with the next step (the MCAP sink holds them until the
        # step anyway, so a crash loses nothing more): one pickle per step, not per scan.
        if isinstance(record, ScanRecord):
            self._scans.append(record)
            return
        batch, self._scans = [*self._scans, record], []
        try:
            pickle.dump(batch, self._stdin, protocol=pickle.HIGHEST_PROTOCOL)
        except (BrokenPipeError, ConnectionResetError):
            self.close()  # raises the child's error
            raise RuntimeError("the recorder process stopped unexpectedly") from None

    def close(self) -> None:
        """Finish the log (interrupted status if no RunSummary came) and wait for the child."""
        if self._closed:
            return
        try:
            if self._scans:
                pickle.dump(self._scans, self._stdin, protocol=pickle.HIGHEST_PROTOCOL)
            pickle.dump(None, self._stdin)
            self._stdin.close()
        except OSError:
            pass
        if not self._ready:
            reply = self._reply()
            self._ready = "ready" in reply
            if not self._ready:
                self._closed = True
                self._proc.wait()
                raise RuntimeError(f"recorder failed: {reply.get('error')}")
        self._closed = True
        reply = self._reply()
        self._proc.wait()
        self._stdout.close()
        if "ok" not in reply:
            raise RuntimeError(f"recorder failed: {reply.get('error')}")
        self.mcap_s, self.rrd_s = float(reply["mcap_s"]), float(reply["rrd_s"])
