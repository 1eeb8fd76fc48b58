"""The run CLI generated from RunConfig: every field by dotted name, aliases, files, errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from explog.overrides import field_name, parse_value
from explog.runargs import ALIASES, parse_run_args
from explorer.config import RunConfig, config_fields, with_values
from explorer.errors import InputError
from explorer.paths import PROJECT_ROOT, resolve_data_path


def _explog(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "explog", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def test_every_field_is_an_option_with_its_docstring_as_help() -> None:
    proc = _explog("run", "--help")
    assert proc.returncode == 0, proc.stderr
    # The help wraps (click's layout, explog.runhelp); compare the words, not the lines.
    text = " ".join(ln.strip("│ ") for ln in proc.stdout.splitlines())
    for name in config_fields():
        assert _flag(name) in text, name
    assert "lambda of U = I * exp(-lambda * cost)." in text
    # The default, once per field that has it, from the dataclass.
    defaults = RunConfig(env_path="x").to_dict()
    fields_at_005 = [
        (part, name)
        for part, values in defaults.items()
        if isinstance(values, dict)
        for name, v in values.items()
        if v == 0.05 and not isinstance(v, bool)
    ]
    assert text.count("[default: 0.05]") == len(fields_at_005) >= 1


def test_dotted_options_set_any_field_and_aliases_still_work(tmp_path: Path) -> None:
    args = parse_run_args(
        [
            "--env",
            "plan.json",
            "--out",
            str(tmp_path),
            "--planner.distance-weight-per-m",
            "0.2",
            "--sensor.range-noise-std-m=0",
            "--max-range-m",
            "3",
            "--resolution-m",
            "0.05",
            "--time-cap-s",
            "60",
            "--weights",
            "w.safetensors",
            "--device",
            "auto",
            "--robot.physics-substeps",
            "2",
            "--score-all",
            "--no-rrd",
        ]
    )
    c = args.config
    assert c.env_path == "plan.json" and c.planner.distance_weight_per_m == 0.2
    assert c.sensor.range_noise_std_m == 0.0 and c.sensor.max_range_m == 3.0
    assert c.mapping.resolution_m == 0.05 and c.planner.time_cap_s == 60.0
    assert c.prediction.weights_path == "w.safetensors" and c.prediction.device == "auto"
    assert c.robot.physics_substeps == 2 and c.score_all and not args.rrd
    assert set(ALIASES) == {
        "--env",
        "--max-range-m",
        "--resolution-m",
        "--time-cap-s",
        "--weights",
        "--device",
        "--log-scans",
    }


def test_config_file_then_flags(tmp_path: Path) -> None:
    toml = tmp_path / "run.toml"
    toml.write_text(
        'env_path = "a.json"\nmethod = "I_v"\nseed = 4\n'
        "[planner]\ndistance_weight_per_m = 0.1\ntime_cap_s = 30\n"
    )
    args = parse_run_args(
        ["--config", str(toml), "--out", "o", "--planner.time-cap-s", "90", "--seed", "5"]
    )
    c = args.config
    assert (c.env_path, c.method, c.seed) == ("a.json", "I_v", 5)
    assert c.planner.distance_weight_per_m == 0.1 and c.planner.time_cap_s == 90.0
    toml.write_text('env_path = "a.json"\n[planner]\nlambda = 0.1\n')
    with pytest.raises(InputError, match="planner.lambda"):
        parse_run_args(["--config", str(toml), "--out", "o"])
    toml.write_text('env_path = "a.json"\n[planner]\ntime_cap_s = "long"\n')
    with pytest.raises(InputError, match="planner.time_cap_s takes a float"):
        parse_run_args(["--config", str(toml), "--out", "o"])


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--seed", "abc"], "--seed"),
        (["--bogus", "1"], "--bogus"),
        (["--planner.n-yaws", "0"], "PlannerConfig.n_yaws"),
        (["--sensor.range-noise-std-m", "-1"], "range_noise_std_m"),
        (["--config", "missing.toml"], "missing.toml"),
    ],
)
def test_parse_and_validation_errors_are_one_line_exit_2(
    two_rooms_path: Path, tmp_path: Path, args: list[str], needle: str
) -> None:
    out = tmp_path / "r"
    proc = _explog("run", "--env", str(two_rooms_path), "--out", str(out), *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert not out.exists()


def test_run_from_a_log_replays_its_config_with_overrides(
    two_rooms_path: Path, tmp_path: Path
) -> None:
    from recorder import read_log

    first = tmp_path / "a"
    proc = _explog(
        "run",
        "--env",
        str(two_rooms_path),
        "--method",
        "I_v",
        "--seed",
        "2",
        "--planner.distance-weight-per-m",
        "0.2",
        "--time-cap-s",
        "20",
        "--out",
        str(first),
        "--no-progress",
        "--no-rrd",
    )
    assert proc.returncode == 0, proc.stderr
    config = RunConfig.from_dict(dict(read_log(first / "run.mcap").start.config))
    assert config.planner.distance_weight_per_m == 0.2 and config.seed == 2
    again = parse_run_args(["--from", str(first / "run.mcap"), "--out", "b", "--seed", "3"])
    assert again.config == with_values(config, {"seed": 3})


def test_version_prints_version_and_commit() -> None:
    proc = _explog("--version")
    assert proc.returncode == 0
    assert proc.stdout.startswith("explog 0.") and "commit" in proc.stdout


def test_shipped_data_is_found_from_any_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    default = RunConfig(env_path="x").prediction.weights_path
    assert resolve_data_path(default) == PROJECT_ROOT / default
    assert resolve_data_path(default).is_file()
    assert resolve_data_path("no/such/file") == Path("no/such/file")
    from explorer.world.floorplan import load_plan

    assert load_plan("datasets/environments/env1.json").plan_id
    from explog.service import load_predictor

    assert load_predictor(RunConfig(env_path="x", method="PI_m")) is not None


def test_field_values_from_text() -> None:
    assert parse_value("planner.n_yaws", "4") == 4
    assert parse_value("sensor.range_noise_std_m", "0") == 0.0
    assert parse_value("score_all", "true") is True
    assert parse_value("sensor.wall_model", "segment") == "segment"
    with pytest.raises(InputError, match="takes an integer"):
        parse_value("planner.n_yaws", "x")
    with pytest.raises(InputError, match="takes one of raster, segment"):
        parse_value("sensor.wall_model", "lidar")
    with pytest.raises(InputError, match="unknown configuration field"):
        field_name("planner.lambda")


def test_a_field_is_named_as_in_the_toml_or_as_the_run_option() -> None:
    for spelling in (
        "planner.distance_weight_per_m",
        "planner.distance-weight-per-m",
        "--planner.distance-weight-per-m",
    ):
        assert field_name(spelling) == "planner.distance_weight_per_m"
    assert field_name("--max-range-m") == "sensor.max_range_m"  # a short alias
    assert field_name("env") == "env_path"


@pytest.mark.parametrize("where", ["flag", "toml", "grid"])
def test_a_bad_choice_is_one_line_exit_2_from_a_flag_a_file_or_a_grid(
    two_rooms_path: Path, tmp_path: Path, where: str
) -> None:
    out = tmp_path / "r"
    if where == "flag":
        args = ["run", "--env", str(two_rooms_path), "--out", str(out), "--device", "tpu"]
    elif where == "toml":
        toml = tmp_path / "run.toml"
        toml.write_text(f'env_path = "{two_rooms_path}"\n[prediction]\ndevice = "tpu"\n')
        args = ["run", "--config", str(toml), "--out", str(out)]
    else:
        grid = "prediction.device=cpu,tpu"
        args = ["sweep", "--env", str(two_rooms_path), "--grid", grid, "--out", str(out)]
    proc = _explog(*args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "takes one of cpu, cuda, auto, got 'tpu'" in lines[0], proc.stderr
    assert not out.exists()


def test_literal_fields_are_checked_when_built_in_code_too() -> None:
    from explorer.config import SensorConfig

    with pytest.raises(InputError, match="SensorConfig.wall_model must be one of raster"):
        SensorConfig(wall_model="lidar")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="wall_model"):
        with_values(RunConfig(env_path="x"), {"sensor.wall_model": 1})


def test_the_option_check_before_tyro_gives_one_line(two_rooms_path: Path, tmp_path: Path) -> None:
    env = ["--env", str(two_rooms_path)]
    cases = [
        (["--out", "o", "--planner.n-yaws"], "--planner.n-yaws needs a value"),
        ([*env, "--out", "o", "stray"], "unknown argument 'stray'"),
        ([*env, "--out", "o", "--score-all=yes"], "--score-all takes no value"),
        ([*env], "pass --out"),
        (["--out", "o"], "pass --env"),
    ]
    for argv, needle in cases:
        with pytest.raises(InputError, match=needle):
            parse_run_args(argv)
    args = parse_run_args([*env, "--out", "o", "--planner.no-wide-search", "--no-score-all"])
    assert args.config.planner.wide_search is False and args.config.score_all is False
