"""The local Ray instance of ``explog sweep --executor ray`` listens on loopback only, with
token authentication from a per-sweep 0600 file that the first line names.

Marked ``ray_slow`` (a local Ray start and a two-run sweep: 20-40 s on 2 loaded cores), so
``make test`` skips it; run it with ``.venv/bin/python -m pytest -m ray_slow
tests/test_ray_loopback.py``.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from explog.executors import is_loopback
from explog.sweep import job_state, run_sweep, sweep_jobs

pytestmark = pytest.mark.ray_slow

QUICK = [("planner.time_cap_s", [("20", 20.0)])]


def _listening() -> list[tuple[str, str, int]]:
    """(process, ip, port) of every listening TCP socket of this process and its children."""
    import psutil

    me = psutil.Process()
    out = []
    for proc in [me, *me.children(recursive=True)]:
        try:
            for c in proc.net_connections(kind="inet"):
                if c.status == psutil.CONN_LISTEN:
                    out.append((proc.name(), c.laddr.ip, c.laddr.port))
        except psutil.Error:
            continue
    return out


def test_loopback_is_told_apart() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("::ffff:127.0.0.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("::") and not is_loopback("192.0.2.2")


def test_a_ray_sweep_listens_on_loopback_only_with_a_token(
    two_rooms_path: Path, tmp_path: Path
) -> None:
    pytest.importorskip("ray")
    pytest.importorskip("psutil")
    home_token = Path.home() / ".ray" / "auth_token"
    home_before = home_token.stat().st_mtime_ns if home_token.exists() else None
    jobs = sweep_jobs([two_rooms_path], ["I_n", "I_v"], [0], tmp_path, grid=QUICK)
    notes: list[str] = []
    sockets: list[tuple[str, str, int]] = []
    token_modes: list[int] = []

    def on_note(line: str) -> None:
        notes.append(line)
        if line.startswith("ray: "):
            token = Path(line.split("token in ", 1)[1].split(",", 1)[0])
            token_modes.append(stat.S_IMODE(token.stat().st_mode))
            token_modes.append(stat.S_IMODE(token.parent.stat().st_mode))
            sockets.extend(_listening())

    def on_done(job: object, result: dict, progress: str) -> None:
        sockets.extend(_listening())  # the workers are up by now

    env_before = {k: os.environ.get(k) for k in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN_PATH")}
    report = run_sweep(jobs, executor="ray", workers=2, on_note=on_note, on_done=on_done)
    assert len(report.ran) == 2 and not report.failed
    assert all(job_state(j) == ("done", "") for j in jobs)
    first = notes[0]
    assert first.startswith("ray: ") and "127.0.0.1 only" in first, first
    assert "token authentication" in first and token_modes == [0o600, 0o700]
    names = {name for name, _, _ in sockets}
    assert {"gcs_server", "raylet"} <= names, sockets  # Ray's own servers were seen
    beyond = [s for s in sockets if not is_loopback(s[1])]
    assert not beyond, f"listening beyond loopback: {beyond}"
    token = Path(first.split("token in ", 1)[1].split(",", 1)[0])
    assert not token.parent.exists()  # the per-sweep token went with the sweep
    assert {k: os.environ.get(k) for k in env_before} == env_before
    home_after = home_token.stat().st_mtime_ns if home_token.exists() else None
    assert home_after == home_before  # nothing written to ~/.ray
