"""``explog sweep --executor ray --address HOST:PORT`` against a cluster started the plain way,
``ray start --head`` on a free local port (2 CPUs, no dashboard, its own temp dir).

Marked ``ray_slow`` (a cluster start and a Ray sweep: about 10 s on a quiet 2-core machine,
over 30 s under load), so ``make test`` skips it; run it with
``.venv/bin/python -m pytest -m ray_slow tests/test_ray_cluster.py``.

The cluster is stopped in a ``finally``, also when the test fails, but not with ``ray stop``:
that stops every Ray process on the machine (other users' clusters and local instances too).
``ray start --block`` keeps the head's processes under one process, in a session of its own;
SIGTERM to that session stops exactly this cluster (Ray's ``--block`` handler ends its
processes), and any process left with the cluster's temp dir on its command line is killed by
its pid.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.ray_slow

RAY = [sys.executable, "-m", "ray.scripts.scripts"]  # this venv's Ray, whatever the PATH
START_TIMEOUT_S = 120


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _left_over(temp_dir: str) -> list[int]:
    """Pids of the processes that still name the cluster's temp dir."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        with contextlib.suppress(OSError):
            if temp_dir.encode() in (proc / "cmdline").read_bytes():
                pids.append(int(proc.name))
    return pids


@contextlib.contextmanager
def ray_cluster() -> Iterator[str]:
    """A head node on free local ports; yields its address (HOST:PORT)."""
    temp_dir = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths
    port = _free_port()
    ports = {
        name: _free_port()
        for name in (
            "node-manager-port",
            "object-manager-port",
            "dashboard-agent-listen-port",
            "dashboard-agent-grpc-port",
            "runtime-env-agent-port",
            "metrics-export-port",
        )
    }
    command = [
        *RAY,
        "start",
        "--head",
        "--block",
        f"--port={port}",
        "--node-ip-address=127.0.0.1",
        f"--temp-dir={temp_dir}",
        "--num-cpus=2",
        "--include-dashboard=false",
        "--disable-usage-stats",
        *(f"--{name}={value}" for name, value in ports.items()),
    ]
    log = open(Path(temp_dir) / "ray-start.log", "w")  # noqa: SIM115 - closed in finally
    head = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            if head.poll() is not None:
                raise RuntimeError(
                    "ray start --head failed: " + (Path(temp_dir) / "ray-start.log").read_text()
                )
            status = subprocess.run(
                [*RAY, "status", f"--address={address}"], capture_output=True, text=True
            )
            if status.returncode == 0:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"the Ray head at {address} did not answer in time")
            time.sleep(0.5)
        yield address
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(head.pid, signal.SIGKILL)
            head.wait(timeout=10)
        log.close()
        end = time.monotonic() + 10
        while _left_over(temp_dir) and time.monotonic() < end:
            time.sleep(0.2)
        for pid in _left_over(temp_dir):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(temp_dir, ignore_errors=True)


def test_a_sweep_joins_a_plain_ray_start_cluster(two_rooms_path: Path, tmp_path: Path) -> None:
    from explog.sweep import job_state, parse_grid, sweep_jobs
    from recorder import read_log

    out = tmp_path / "sweep"
    with ray_cluster() as address:
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "explog",
                "sweep",
                str(two_rooms_path),
                "--methods",
                "I_n,I_v",
                "--seeds",
                "0",
                "--grid",
                "planner.time_cap_s=5",
                "--executor",
                "ray",
                "--address",
                address,
                "--out",
                str(out),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
        assert "ray: 2 CPUs" in done.stderr
        assert "2 runs done now, 0 already done" in done.stderr
    grid = parse_grid(["planner.time_cap_s=5"])
    jobs = sweep_jobs([two_rooms_path], ["I_n", "I_v"], [0], out, grid=grid)
    for job in jobs:
        assert job_state(job) == ("done", ""), job.label
        log = read_log(job.out_dir / "run.mcap")
        assert log.complete and dict(log.start.config)["method"] == job.config.method
    assert "| env | I_n | I_v |" in done.stdout  # Table II, one column per method
    rows = [ln.split(" | ") for ln in done.stdout.splitlines() if ln.startswith("| two_rooms |")]
    long = sorted(row[1:3] for row in rows if len(row) > 3)  # the per-method table: method, n
    assert long == [["I_n", "1"], ["I_v", "1"]], done.stdout
