"""Screenshots of the viewer's three tabs, as a new user sees them (docs/viewer/*.png).

    .venv/bin/python docs/viewer/shoot.py RUN_DIR SCREENSHOT_TOOL [--size 1400,760]

RUN_DIR holds an explog run's ``run.mcap`` and ``run.rrd`` (e.g. ``explog run --env
datasets/environments/env1.json --method PI_m --seed 0 --planner.time-cap-s 45``);
SCREENSHOT_TOOL is a headless-Chromium screenshot script taking ``URL OUT WAIT_S SIZE`` (the
project's is kept beside the repository). For each tab the run's own blueprint is written with
that tab active (``.rbl``), the recording and the blueprint are served with ``rerun
--serve-web`` on 127.0.0.1, and the page is shot after a real wait.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from recorder import read_log
from recorder.rrd_writer import blueprint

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
    log = read_log(args.run_dir / "run.mcap")
    start = log.start
    units = tuple(dict.fromkeys(start.units[m] for m in start.metrics))
    rerun = Path(sys.executable).parent / "rerun"
    for k, name in enumerate(TABS):
        with tempfile.TemporaryDirectory() as tmp:
            rbl = Path(tmp) / f"{name}.rbl"
            blueprint(start.geometry, units, start.method, active_tab=k).save("explog", rbl)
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
                    str(args.run_dir / "run.rrd"),
                    str(rbl),
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env={"CI": "1", "PATH": "/usr/bin:/bin"},
            )
            try:
                time.sleep(4)
                out = args.out / f"tab_{name}.png"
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
                )
                print(out)
            finally:
                server.terminate()
                server.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
