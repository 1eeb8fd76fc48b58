"""Screenshots of the viewer's three tabs, as a new user sees them (docs/viewer/*.png).

    .venv/bin/python docs/viewer/shoot.py RUN_DIR SCREENSHOT_TOOL [--size 1400,760]

RUN_DIR holds an explog run's ``run.mcap`` (e.g. ``explog run --env
datasets/environments/env1.json --method PI_m --seed 0 --planner.time-cap-s 45``);
SCREENSHOT_TOOL is a headless-Chromium screenshot script taking ``URL OUT WAIT_S SIZE`` (the
project's is kept beside the repository). For each tab the recording is rebuilt from the log
with that tab active (``replay_to_rrd(active_tab=...)``), served with ``rerun --serve-web`` on
127.0.0.1, and the page is shot after a real wait (90 s on a busy 2-core
machine with software rendering; 30 s when it is quiet).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from recorder import replay_to_rrd

TABS = ("map", "prediction", "variance")
URL = "http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("tool", type=Path)
    ap.add_argument("--size", default="1400,760")
    ap.add_argument("--wait-s", type=float, default=30.0)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    args = ap.parse_args()
    rerun = Path(sys.executable).parent / "rerun"
    for k, name in enumerate(TABS):
        with tempfile.TemporaryDirectory() as tmp:
            rrd = Path(tmp) / f"{name}.rrd"
            replay_to_rrd(args.run_dir / "run.mcap", rrd, active_tab=k)
            web, grpc = 9190 + k, 9976 + k
            server = subprocess.Popen(
                [
                    str(rerun),
                    "--serve-web",
                    "--bind",
                    "127.0.0.1",
                    "--web-viewer-port",
                    str(web),
                    "--port",
                    str(grpc),
                    str(rrd),
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env={"CI": "1", "PATH": "/usr/bin:/bin"},
                start_new_session=True,  # the wrapper starts the viewer binary: stop both
            )
            try:
                time.sleep(4)
                out = args.out / f"tab_{name}.png"
                # A fresh browser profile: the web viewer keeps the last blueprint per
                # application in the browser's storage, which would hide this one.
                subprocess.run(
                    [
                        sys.executable,
                        str(args.tool),
                        URL.format(web=web, grpc=grpc),
                        str(out),
                        str(args.wait_s),
                        args.size,
                    ],
                    check=True,
                    env={**os.environ, "HOME": tmp},
                )
                print(out)
            finally:
                os.killpg(server.pid, signal.SIGTERM)
                server.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
