"""The recorder's child process (``python -m recorder.child``); see :mod:`recorder.background`.

Not imported by the package: running it with ``-m`` must not find it already imported.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import sys
from pathlib import Path
from typing import Any

from recorder.writer import DISCARD, RunWriter, remove_empty


def _serve(args: list[str]) -> int:
    """Child side: ``out_dir name rrd(0/1) flush_every_steps [created folders...]``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    out_dir, name, rrd, flush = Path(args[0]), args[1], args[2] == "1", int(args[3])
    created = [Path(a) for a in args[4:]]
    source = sys.stdin.buffer
    reply: dict[str, Any]

    parent_gone = False

    def say(message: dict[str, Any]) -> None:
        # A parent that died must not cost the log: stop talking, keep writing what came.
        nonlocal parent_gone
        if parent_gone:
            return
        try:
            sys.stdout.write(json.dumps(message) + "\n")
            sys.stdout.flush()
        except OSError:
            parent_gone = True

    try:
        writer = RunWriter(out_dir, name, rrd, overwrite=True, flush_every_steps=flush)
    except BaseException as exc:
        say({"error": f"{type(exc).__name__}: {exc}"})
        return 1
    say({"ready": True})
    started = False
    keep = True
    try:
        index = 0
        while True:
            try:
                batch = pickle.load(source)
            except (EOFError, pickle.UnpicklingError, OSError):
                break  # the parent died (maybe mid-batch): close what we have (interrupted)
            if batch is None or batch == DISCARD:
                keep = batch is None  # DISCARD: the run failed, leave nothing
                break
            for record in batch:
                writer.write(record)
                started = True
            # Each step is flushed to the OS by the MCAP sink as it is written; a batch of the
            # start or of the last scans is flushed here. Then the parent may drop the batch.
            writer.flush()
            say({"ack": index})
            index += 1
        writer.close(keep=keep)
        if not started:  # the parent died before the run began: leave no empty folder
            remove_empty(created)
        reply = {"ok": True, "mcap_s": writer.mcap_s, "rrd_s": writer.rrd_s}
    except BaseException as exc:
        try:
            writer.close()
        finally:
            reply = {"error": f"{type(exc).__name__}: {exc}"}
    say(reply)
    return 0 if "ok" in reply else 1


if __name__ == "__main__":
    code = _serve(sys.argv[1:])
    # Both files are closed and fsynced and the parent has its reply: skip the interpreter's
    # teardown (rerun's exit hooks alone take tens of milliseconds the parent would wait for).
    sys.stdout.flush()
    os._exit(code)
