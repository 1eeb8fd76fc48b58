"""Regression tests for users: the pytest plugin, `explog verify LOG|DIR...`, `explog reproduce`.

The project's own stored logs (datasets/reference_logs, datasets/sweep_fixture) are checked
through the plugin, as a user would check theirs.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from explog.testing import assert_recomputes, assert_reproduces
from explorer.records import StepRecord
from explorer.registry import SHIPPED_METRICS as METHODS
from recorder import RunWriter, read_log

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "datasets" / "reference_logs"
FIXTURE = ROOT / "datasets" / "sweep_fixture"
ENV1 = LOGS / "env1_I_m_s0.mcap"

REGENERATE = (
    "if the change of the runs is intended, regenerate the stored logs on a clean tree with the "
    "commands in datasets/README.md (reference_logs, sweep_fixture)"
)

USER_TEST = """\
from explog.testing import assert_recomputes
def test_log_recomputes(explog_log):
    assert_recomputes(explog_log)
"""


@pytest.mark.explog_logs("datasets/reference_logs", "datasets/sweep_fixture")
def test_stored_logs_recompute(explog_log: Path) -> None:
    try:
        assert_recomputes(explog_log)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\n{REGENERATE}") from None


@pytest.mark.slow
@pytest.mark.explog_logs(
    "datasets/reference_logs/env1_I_m_s0.mcap",
    "datasets/sweep_fixture/two_rooms/PI_var1/seed0/run.mcap",  # all seven metrics, network
    "datasets/sweep_fixture/two_rooms/I_n/seed1/run.mcap",
)
def test_stored_logs_reproduce(explog_log: Path) -> None:
    try:
        assert_reproduces(explog_log)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\n{REGENERATE}") from None


@pytest.mark.explog_logs("datasets/sweep_fixture")
def test_sweep_fixture_holds_every_method_and_seed_scored_with_all_metrics(
    explog_logs: list[Path],
) -> None:
    seen = set()
    for path in explog_logs:
        log = read_log(path)
        cfg = log.start.config
        assert log.status == "finished" and not log.truncated, path
        assert cfg["score_all"] and log.start.metrics == METHODS, path
        seen.add((cfg["method"], cfg["seed"]))
    assert seen == {(m, s) for m in METHODS for s in (0, 1, 2)}
    assert sum(p.stat().st_size for p in explog_logs) < 10e6


def tampered_copy(src: Path, out_dir: Path, *, step: int, metric: str, delta: float) -> Path:
    """The log rewritten record for record, with one viewpoint value of one step changed."""
    log = read_log(src)
    with RunWriter(out_dir, name="run", rrd=False) as writer:
        for record in log.records():
            if isinstance(record, StepRecord) and record.step == step:
                values = {k: np.array(v, copy=True) for k, v in record.viewpoints.values.items()}
                values[metric][0] += delta
                vps = dataclasses.replace(record.viewpoints, values=values)
                record = dataclasses.replace(record, viewpoints=vps)
            writer.write(record)
    return writer.mcap_path


def truncated_copy(src: Path, out: Path, fraction: float = 0.5) -> Path:
    data = src.read_bytes()
    out.write_bytes(data[: int(len(data) * fraction)])
    return out


@pytest.fixture(scope="module")
def tampered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """env1_I_m_s0 with the I_m value of viewpoint 0 at step 2 raised by 1e-3."""
    return tampered_copy(
        ENV1, tmp_path_factory.mktemp("tampered"), step=2, metric="I_m", delta=1e-3
    )


def _user_pytest(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """pytest on a user's three-line test file, the plugin loaded through its entry point.

    The entry point is taken from pyproject.toml and installed as a stand-alone distribution
    on PYTHONPATH (the shared development install may predate it): what a user who
    installed explog gets, no ``-p`` and no conftest.
    """
    site = tmp_path / "site"
    dist = site / "explog_entry_point_check-0.dist-info"
    dist.mkdir(parents=True, exist_ok=True)
    (dist / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: explog-entry-point-check\nVersion: 0\n"
    )
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    points = project["entry-points"]["pytest11"]
    (dist / "entry_points.txt").write_text(
        "[pytest11]\n" + "".join(f"{k} = {v}\n" for k, v in points.items())
    )
    user = tmp_path / "user"
    user.mkdir(exist_ok=True)
    (user / "test_my_logs.py").write_text(USER_TEST)
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}
    env["PYTHONPATH"] = os.pathsep.join([str(site), str(ROOT)])
    env["COLUMNS"] = "500"  # the short summary keeps the whole failure message
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-rA", *args],
        cwd=user,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_a_users_three_line_test_passes_on_stored_logs_and_names_the_changed_step(
    tmp_path: Path, tampered: Path
) -> None:
    assert len(USER_TEST.strip().splitlines()) == 3
    # One session over copies of the two stored logs and the changed log, in the user's
    # folder (a path outside it would make pytest take explog's pyproject.toml as its ini).
    user = tmp_path / "user"
    shutil.copytree(LOGS, user / "logs")
    shutil.copy(tampered, user / "changed.mcap")
    run = _user_pytest(tmp_path, "--explog-logs", "logs", "--explog-logs", "changed.mcap")
    assert run.returncode == 1, run.stdout + run.stderr
    assert "1 failed, 2 passed" in run.stdout
    for name in ("logs/env1_I_m_s0.mcap", "logs/two_rooms_PI_m_s0_all.mcap"):
        assert f"PASSED test_my_logs.py::test_log_recomputes[{name}]" in run.stdout
    failed = [ln for ln in run.stdout.splitlines() if ln.startswith("FAILED")]
    assert len(failed) == 1 and "test_log_recomputes[changed.mcap]" in failed[0]
    assert "step 2, metric I_m: viewpoint 0" in failed[0]
    none = _user_pytest(tmp_path)  # no logs configured: an error, not a silent skip
    assert none.returncode == 2 and "explog_log needs logs: pass --explog-logs" in none.stdout


def test_assert_recomputes_names_step_metric_and_viewpoint(tampered: Path) -> None:
    with pytest.raises(AssertionError, match=r"step 2, metric I_m: viewpoint 0 recomputes"):
        assert_recomputes(tampered)
    assert_recomputes(ENV1)


def test_partial_logs_fail_unless_allowed(tmp_path: Path) -> None:
    cut = truncated_copy(ENV1, tmp_path / "cut.mcap.partial")
    n = len(read_log(cut).steps)
    assert 0 < n < 35
    with pytest.raises(AssertionError, match=f"truncated; {n} of {n} steps checked"):
        assert_recomputes(cut)
    assert_recomputes(cut, allow_partial=True)
    # Compared as a prefix: every step it holds reproduced, and still not a pass.
    with pytest.raises(AssertionError, match=f"holds {n} steps of an unfinished run; all {n} rep"):
        assert_reproduces(cut)


def _other_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    import analysis.provenance as provenance

    real = dict(provenance.package_versions())
    monkeypatch.setattr(provenance, "package_versions", lambda: {**real, "numba": "0.1.0"})


def test_another_platform_is_named_and_compared_with_the_documented_tolerance(
    monkeypatch: pytest.MonkeyPatch, tampered: Path
) -> None:
    from analysis.recompute import RECOMPUTE_TOLERANCE, verify_log
    from explog.reproduce import reproduce_log

    _other_numba(monkeypatch)
    result = verify_log(ENV1)
    assert result.ok and result.tolerance == RECOMPUTE_TOLERANCE
    assert any(p.startswith("numba ") and "0.1.0 here" in p for p in result.platform)
    with pytest.raises(AssertionError, match=r"step 2, metric I_m.*numba .* 0\.1\.0 here"):
        assert_recomputes(tampered)  # 1e-3 is beyond the tolerance
    with pytest.raises(pytest.skip.Exception, match="numba"):
        assert_recomputes(ENV1, on_platform_difference="skip")
    rep = reproduce_log(ENV1)
    assert rep.ok and rep.mode == "tolerance" and "numba" in rep.describe()
    with pytest.raises(pytest.skip.Exception, match="numba"):
        assert_reproduces(ENV1, on_platform_difference="skip")


def _cli(*args: str):  # type: ignore[no-untyped-def]
    from typer.testing import CliRunner

    from explog.cli import app

    return CliRunner().invoke(app, list(args))


def test_verify_many_logs_and_folders_with_the_exit_code_rule(
    tmp_path: Path, tampered: Path
) -> None:
    ok = _cli("verify", str(LOGS), str(FIXTURE / "two_rooms" / "I_m"))
    assert ok.exit_code == 0, ok.output
    assert "5 logs: 5 ok, 0 mismatch" in ok.output

    bad = _cli("verify", str(LOGS), str(tampered))
    assert bad.exit_code == 1
    assert f"MISMATCH {tampered}: step 2, metric I_m: viewpoint 0" in bad.output

    (tmp_path / "cut").mkdir()
    cut = truncated_copy(ENV1, tmp_path / "cut" / "run.mcap.partial")
    part = _cli("verify", str(tmp_path / "cut"))
    n = len(read_log(cut).steps)
    assert part.exit_code == 1 and f"PARTIAL {cut}: truncated;" in part.output
    assert f"of {n} steps checked" in part.output

    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    for args in ([str(empty)], [str(tmp_path / "missing.mcap")], [str(LOGS), "--tolerance", "-1"]):
        r = _cli("verify", *args)
        assert r.exit_code == 2 and r.output.count("explog: error:") == 1, (args, r.output)
    junk = _cli("verify", str(LOGS), str(tmp_path / "junk.mcap"))
    assert junk.exit_code == 2 and "2 ok" in junk.output and "1 unreadable" in junk.output


def test_reproduce_names_the_first_differing_step_channel_and_field(
    tmp_path: Path, tampered: Path
) -> None:
    bad = _cli("reproduce", str(tampered))
    assert bad.exit_code == 1
    assert "not reproduced (bit for bit): step 2, channel /planner/viewpoints" in bad.output
    assert "viewpoints.values[I_m][0]" in bad.output
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    junk = _cli("reproduce", str(tmp_path / "junk.mcap"))
    assert junk.exit_code == 2 and junk.output.count("explog: error:") == 1
    assert _cli("reproduce", str(ENV1), "--mode", "fuzzy").exit_code == 2


def test_reproduce_refuses_weights_other_than_the_logs(monkeypatch: pytest.MonkeyPatch) -> None:
    import explog.reproduce

    monkeypatch.setattr(explog.reproduce, "recorded_weights_sha256", lambda log: "0" * 64)
    r = _cli("reproduce", str(FIXTURE / "two_rooms" / "PI_var1" / "seed0" / "run.mcap"))
    assert r.exit_code == 2 and "the log's run used 000000000000" in r.output
    assert r.output.count("explog: error:") == 1
