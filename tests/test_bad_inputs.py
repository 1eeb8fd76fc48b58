"""Issue 10 defects 6 and 7: bad input ends in one line and exit 2 with nothing left behind;
signals give 130 / 143; plan validation is linear in the vertices."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from explog import signals
from explog.app import _exit_code
from explog.cli import app
from explorer.errors import InputError
from explorer.world import floorplan
from explorer.world.floorplan import parse_plan

ROOT = Path(__file__).resolve().parents[1]
TWO_ROOMS = ROOT / "tests" / "data" / "two_rooms.json"
runner = CliRunner()


def _run(*args: str) -> tuple[int, str]:
    result = runner.invoke(
        app, ["run", "--env", str(TWO_ROOMS), "--no-rrd", "--no-progress", *args]
    )
    return result.exit_code, result.output


def _one_error_line(output: str) -> bool:
    lines = [ln for ln in output.strip().splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("explog: error:") and "Traceback" not in output


def test_out_is_a_file_or_below_a_file(tmp_path: Path) -> None:
    afile = tmp_path / "a_file"
    afile.write_text("x")
    for out in (afile, afile / "sub"):
        code, output = _run("--out", str(out))
        assert code == 2 and _one_error_line(output), output
        assert afile.read_text() == "x"


def test_unwritable_out_and_long_name_leave_no_folder(tmp_path: Path) -> None:
    code, output = _run("--out", "/proc/explog-unwritable/run")
    assert code == 2 and _one_error_line(output), output
    code, output = _run("--out", str(tmp_path / "n" / "m"), "--name", "n" * 300)
    assert code == 2 and _one_error_line(output) and "at most 200" in output
    assert not (tmp_path / "n").exists()  # the folder was not created


def test_failed_run_removes_the_folders_it_made(tmp_path: Path) -> None:
    plan = tmp_path / "tiny.json"
    plan.write_text(
        '{"verts": [[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], "id": "tiny", '
        '"room_category": {}, "room_num": 0, "bbox": {"min": [0, 0], "max": [0.2, 0.2]}}'
    )
    result = runner.invoke(
        app, ["run", "--env", str(plan), "--out", str(tmp_path / "x" / "y"), "--no-progress"]
    )
    assert result.exit_code == 2, result.output
    assert not (tmp_path / "x").exists()


def test_memory_exhausting_values_are_refused_in_validation(tmp_path: Path) -> None:
    code, output = _run("--out", str(tmp_path / "r"), "--sensor.max-range-m", "1e9")
    assert code == 2 and _one_error_line(output) and "max_range_m" in output
    huge = tmp_path / "huge.json"
    huge.write_text(
        '{"verts": [[0, 0], [1e300, 0], [1e300, 1e300], [0, 1e300]], "id": "huge", '
        '"room_category": {}, "room_num": 0, "bbox": {"min": [0, 0], "max": [1e300, 1e300]}}'
    )
    result = runner.invoke(app, ["run", "--env", str(huge), "--out", str(tmp_path / "h")])
    assert result.exit_code == 2 and _one_error_line(result.output), result.output
    assert not (tmp_path / "r").exists() and not (tmp_path / "h").exists()


def test_cuda_without_cuda_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # a machine without CUDA
    code, output = _run(
        "--out", str(tmp_path / "c"), "--method", "PI_m", "--prediction.device", "cuda"
    )
    assert code == 2 and _one_error_line(output) and "cuda" in output
    assert not (tmp_path / "c").exists()


def test_full_disk_is_one_line_and_no_final_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from explog.service import build_config, run_experiment
    from recorder import mcap_writer

    real_step, real_close = mcap_writer.McapSink.step, mcap_writer.McapSink.close
    enospc = OSError(28, "No space left on device", str(tmp_path / "d" / "run.mcap.partial"))

    def full(self: mcap_writer.McapSink, step: object) -> None:
        if getattr(step, "step", 0) >= 2:  # the disk fills up at step 2: nothing fits any more
            raise enospc
        real_step(self, step)  # type: ignore[arg-type]

    def close(self: mcap_writer.McapSink) -> None:
        real_close(self)
        raise enospc  # the footer did not fit either

    monkeypatch.setattr(mcap_writer.McapSink, "step", full)
    monkeypatch.setattr(mcap_writer.McapSink, "close", close)
    config = build_config(TWO_ROOMS, "I_n", 0)
    with pytest.raises(OSError):
        run_experiment(config, tmp_path / "d", rrd=False, background=False)
    assert not (tmp_path / "d" / "run.mcap").exists()  # nothing under the final name


def test_oserror_in_the_cli_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import explog.service as run_module

    def full(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device", "run.mcap.partial")

    monkeypatch.setattr(run_module, "run_experiment", full)
    code, output = _run("--out", str(tmp_path / "f"))
    assert code == 2 and _one_error_line(output) and "No space left" in output


def test_usage_errors_are_one_line_exit_2() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "explog", "info"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == 2 and _one_error_line(done.stderr), done.stderr


def test_a_signal_maps_to_128_plus_its_number(monkeypatch: pytest.MonkeyPatch) -> None:
    # A second signal can surface inside numba as SystemError: still 143, one line.
    from typer._click.exceptions import ClickException

    monkeypatch.setattr(signals, "received", [signal.SIGTERM])
    assert _exit_code(SystemError("error return without exception set"), ClickException) == 143
    monkeypatch.setattr(signals, "received", [signal.SIGINT])
    assert _exit_code(KeyboardInterrupt(), ClickException) == 130
    monkeypatch.setattr(signals, "received", [])
    with pytest.raises(SystemError):
        _exit_code(SystemError("a bug, no signal"), ClickException)


def test_sigterm_during_a_run_exits_143(tmp_path: Path) -> None:
    from recorder import read_log

    out = tmp_path / "r"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "explog",
            "run",
            "--env",
            str(ROOT / "datasets/environments/env1.json"),
        ]
        + ["--out", str(out), "--no-rrd", "--no-progress"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    steps = 0
    while steps < 1 and time.time() < deadline:
        time.sleep(0.1)
        try:
            steps = len(read_log(out / "run.mcap.partial").steps)
        except (InputError, FileNotFoundError):
            pass
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert read_log(out / "run.mcap").status == "interrupted"


def _star(n: int, *, cross: bool = False) -> str:
    from explog.benchmarks.plan_size import star_plan

    text = star_plan(n)
    if cross:  # swap two neighbouring vertices far apart in the list: the outline crosses
        import json

        data = json.loads(text)
        v = data["verts"]
        v[n // 3], v[n // 3 + 1] = v[n // 3 + 1], v[n // 3]
        text = json.dumps(data)
    return text


def test_large_plans_are_checked_fast_and_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    # Defect 7: all pairs of edges were tested (20000 vertices: minutes). The grid-bucketed
    # check must find the same answers as the all-pairs one.
    plan = parse_plan(_star(20000), source="star")
    assert len(plan.verts) == 20000
    with pytest.raises(InputError, match="intersect or touch"):
        parse_plan(_star(3000, cross=True), source="crossed")
    rng = np.random.default_rng(7)
    polygons = [rng.uniform(0, 5, (int(rng.integers(4, 30)), 2)) for _ in range(150)]
    polygons += [np.round(p) for p in polygons[:30]]  # collinear and touching cases

    def answers() -> list[str]:
        out = []
        for verts in polygons:
            try:
                floorplan._check_simple(verts, "p")
                out.append("ok")
            except InputError as exc:
                out.append(str(exc))
        return out

    fast = answers()
    monkeypatch.setattr(floorplan, "_candidate_pairs", lambda *a, **k: None)
    assert answers() == fast and "ok" in fast and len(set(fast)) > 2


def test_count_options_and_config_floats_are_bounded_at_their_limits() -> None:
    """The bounds of issue 33 item 6 refuse exactly past their limit (docs/method.md 9.6)."""
    from explorer.config import RunConfig, with_values
    from explorer.validation import BOUNDS, COUNT_BOUNDS, LOWER_BOUNDS, check_count

    for option, (high, _) in COUNT_BOUNDS.items():
        assert check_count(option, high) == high
        for bad in (high + 1, -1, True):
            with pytest.raises(InputError, match=option):
                check_count(option, bad)  # type: ignore[arg-type]
    base = RunConfig(env_path=str(TWO_ROOMS))
    periodic = with_values(base, {"planner.replanning": "periodic"})
    for name in ("sensor.scan_period_s", "planner.replan_period_s"):
        high = BOUNDS[name][0]
        assert with_values(periodic, {name: high}) is not None
        for bad in (high * 1.01, 1e300):
            with pytest.raises(InputError, match=name):
                with_values(periodic, {name: bad})
    for name in ("sensor.fov_rad", "robot.angular_speed_radps", "robot.linear_speed_mps"):
        low = LOWER_BOUNDS[name][0]
        assert with_values(base, {name: low}) is not None
        with pytest.raises(InputError, match=name):
            with_values(base, {name: 1e-300})


def test_deep_json_and_yaml_are_refused_in_well_under_a_second() -> None:
    """A linear scan refuses them before the parser recurses (CPU time: the machine may be
    loaded); the shipped plans and maps nest a few levels and pass."""
    from explorer import safe_io

    deep = {
        "JSON": ("[" * 20_000 + "]" * 20_000, safe_io.json_loads),
        "YAML": ("a: " + "{b: " * 20_000 + "1" + "}" * 20_000, safe_io.yaml_safe_load),
        "YAML blocks": ("- " * 20_000 + "1", safe_io.yaml_safe_load),
    }
    for kind, (text, load) in deep.items():
        t0 = time.process_time()
        with pytest.raises(InputError, match="nested too deeply"):
            load(text, "f")
        assert time.process_time() - t0 < 0.5, kind
    for path in [*ROOT.glob("tests/data/**/*.yaml"), *ROOT.glob("datasets/environments/*.json")]:
        text = path.read_text()
        assert safe_io.nesting_depth(text, yaml_blocks=path.suffix == ".yaml") <= 8, path
    assert safe_io.yaml_safe_load("origin: [0, 0, 0]\nimage: 'a[[[.pgm'\n", "f")["origin"]
