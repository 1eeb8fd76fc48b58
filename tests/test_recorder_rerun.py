"""The Rerun side: files the rerun CLI accepts, replay from MCAP, map colours, commands."""

from __future__ import annotations

import math
import shutil
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from explog import viewer
from explog.cli import app
from explog.viewer import WebAddress
from explorer.errors import InputError
from explorer.records import PredictionSet
from recorder import RunWriter, read_log, replay_to_rrd
from recorder.rrd_writer import occupancy_u8
from tests.recorder_fixtures import make_run

RERUN = str(Path(sys.executable).parent / "rerun")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rerun") / "run"
    with RunWriter(out, name="run", rrd=True) as writer:
        for record in make_run(6, n_steps=4, scans_per_step=6):
            writer.write(record)
    return out


def _rerun(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([RERUN, *args], capture_output=True, text=True, timeout=120)


def test_rerun_cli_accepts_both_files(run_dir: Path) -> None:
    assert not list(run_dir.glob("*.partial"))
    check = _rerun("mcap", "check", str(run_dir / "run.mcap"))
    assert check.returncode == 0, check.stdout + check.stderr
    verify = _rerun("rrd", "verify", str(run_dir / "run.rrd"))
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_replay_rebuilds_a_recording_from_the_mcap_alone(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "again.rrd"
    log = replay_to_rrd(run_dir / "run.mcap", out)
    assert len(log.steps) == 4 and out.is_file() and out.stat().st_size > 10_000
    assert _rerun("rrd", "verify", str(out)).returncode == 0
    with pytest.raises(InputError, match="already exists"):
        replay_to_rrd(run_dir / "run.mcap", out)
    with pytest.raises(InputError, match=r"\.rrd"):
        replay_to_rrd(run_dir / "run.mcap", tmp_path / "again.mcap")


def test_occupancy_uses_the_rviz_map_convention() -> None:
    log_odds = np.array([[0.0, math.log(0.97 / 0.03), math.log(0.12 / 0.88), 5.0]], np.float32)
    observed = np.array([[True, True, True, False]])
    assert occupancy_u8(log_odds, observed).tolist() == [[50, 97, 12, 255]]


def test_prediction_layers_average_overlaps_and_clip_to_the_map() -> None:
    mean = np.stack([np.full((4, 4), 0.2), np.full((4, 4), 0.6)]).astype(np.float32)
    var = np.stack([np.full((4, 4), 0.01), np.full((4, 4), 0.03)]).astype(np.float32)
    offsets = np.array([[0, 0], [2, -2]], np.int32)  # the second patch hangs off the left edge
    merged = PredictionSet(offsets, mean, var).on_grid((6, 6))
    m, v, covered = merged.mean, merged.variance, merged.count > 0
    assert covered.sum() == 16 + 8 - 4  # overlap counted once
    assert math.isclose(m[1, 1], 0.2, rel_tol=1e-6) and math.isclose(m[3, 1], 0.4, rel_tol=1e-6)
    assert math.isclose(m[5, 0], 0.6, rel_tol=1e-6) and math.isclose(v[3, 0], 0.02, rel_tol=1e-6)
    assert not covered[5, 3] and m[5, 3] == 0


def test_info_describes_the_log(run_dir: Path) -> None:
    result = CliRunner().invoke(app, ["info", str(run_dir / "run.mcap")])
    assert result.exit_code == 0, result.output
    for text in ("finished", "I_m", "decision steps    4", "/explog/step", "/map", "channels"):
        assert text in result.output
    log = read_log(run_dir / "run.mcap")
    assert f"scans             {len(log.scans)}" in result.output


def test_view_builds_the_viewer_command(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DISPLAY", ":0")
    rrd = run_dir / "run.rrd"
    command = viewer.view_log(rrd, dry_run=True)
    assert Path(command[0]).name.startswith("rerun") or command[-2:] == ["-m", "rerun_cli"]
    assert command[-1] == str(rrd)
    replayed = Path(viewer.view_log(run_dir / "run.mcap", dry_run=True)[-1])
    try:
        assert replayed.suffix == ".rrd" and replayed.is_file()
    finally:
        shutil.rmtree(replayed.parent)


def test_view_without_a_display_says_so_and_exits_2(
    run_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    result = CliRunner().invoke(app, ["view", str(run_dir / "run.rrd")])
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and "no display" in result.output
    assert "--web" in result.output


def test_view_web_serves_the_recording_for_a_browser(
    run_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)  # --web needs no display
    address = WebAddress(web_port=19090, grpc_port=19876)
    command = viewer.view_log(run_dir / "run.rrd", web=True, address=address, dry_run=True)
    assert "--serve-web" in command and command[-1] == str(run_dir / "run.rrd")
    assert command[command.index("--bind") + 1] == "127.0.0.1"  # not every interface
    assert command[command.index("--web-viewer-port") + 1] == "19090"
    assert command[command.index("--port") + 1] == "19876"
    assert address.url == (
        "http://127.0.0.1:19090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A19876%2Fproxy"
    )
    assert WebAddress(bind="0.0.0.0").host == "127.0.0.1"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def held_port() -> Iterator[int]:
    """A port another process listens on, as a second viewer would."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield int(s.getsockname()[1])


@pytest.mark.parametrize("option", ["--web-port", "--grpc-port"])
def test_view_web_on_a_busy_port_says_so_and_exits_2(
    run_dir: Path, held_port: int, option: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    started: list[object] = []
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: started.append(a))
    other = "--grpc-port" if option == "--web-port" else "--web-port"
    args = ["view", str(run_dir / "run.mcap"), "--web", option, str(held_port)]
    result = CliRunner().invoke(app, [*args, other, str(_free_port())])
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert "\n" not in line and f"port {held_port} on 127.0.0.1 is in use" in line
    assert option in line and not started  # no viewer was started


def test_live_web_run_on_a_busy_port_exits_2_before_running(
    two_rooms_path: Path, tmp_path: Path, held_port: int
) -> None:
    args = ["run", "--env", str(two_rooms_path), "--out", str(tmp_path / "x"), "--live"]
    result = CliRunner().invoke(app, [*args, "--web", "--web-port", str(held_port)])
    assert result.exit_code == 2, result.output
    assert f"port {held_port}" in result.output and "--web-port" in result.output
    assert not (tmp_path / "x").exists()


def test_live_run_options_are_checked(
    two_rooms_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")

    base = ["run", "--env", str(two_rooms_path), "--out", str(tmp_path / "x")]
    web_alone = CliRunner().invoke(app, [*base, "--web"])
    assert web_alone.exit_code == 2 and "--live" in web_alone.output
    no_display = CliRunner().invoke(app, [*base, "--live"])
    assert no_display.exit_code == 2 and "no display" in no_display.output
    assert not (tmp_path / "x").exists()


def test_live_web_stream_is_served_while_the_file_is_written(tmp_path: Path) -> None:
    from explog import viewer
    from recorder.rrd_writer import Live

    address = WebAddress(web_port=_free_port(), grpc_port=_free_port())
    server = viewer.start_web_viewer(address)
    try:
        for port in (address.grpc_port, address.web_port):  # both listen, on 127.0.0.1
            with socket.create_connection(("127.0.0.1", port), timeout=5):
                pass
        live = Live("web", grpc_port=address.grpc_port)
        records = make_run(8, n_steps=3, scans_per_step=2)
        writer = RunWriter(tmp_path, name="live", rrd=True, live=live)
        try:
            for record in records:
                writer.write(record)
        finally:
            writer.close()
        assert server.poll() is None  # still serving the streamed run
    finally:
        viewer.stop(server)
    viewer.check_ports_free(address)  # stopped whole: nothing of it holds the ports
    assert _rerun("rrd", "verify", str(tmp_path / "live.rrd")).returncode == 0


def test_view_bind_off_loopback_prints_the_real_address_and_a_warning() -> None:
    local = WebAddress(web_port=19090, grpc_port=19876)
    assert local.is_loopback and len(local.announcement()) == 1
    assert WebAddress(bind="localhost").is_loopback and WebAddress(bind="::1").is_loopback
    every = WebAddress(web_port=19090, grpc_port=19876, bind="0.0.0.0")
    url, warning = every.announcement()
    host = socket.gethostname()
    assert f"http://{host}:19090/" in url and "127.0.0.1" not in url
    assert "warning" in warning and "0.0.0.0:19090" in warning and "every interface" in warning
    lan = WebAddress(web_port=19090, grpc_port=19876, bind="192.0.2.7")
    url, warning = lan.announcement()
    assert url.endswith(
        "http://192.0.2.7:19090/?url=rerun%2Bhttp%3A%2F%2F192.0.2.7%3A19876%2Fproxy"
    )
    assert "192.0.2.7:19090" in warning and "without authentication" in warning
    assert "[::]:9090" in WebAddress(bind="::").announcement()[1]
