"""Stored reference logs: everything a decision used is in the log, and recomputes exactly."""

from __future__ import annotations

from pathlib import Path

import pytest

from analysis.recompute import recompute_log
from explorer.registry import SHIPPED_METRICS
from recorder import read_log

LOGS = Path(__file__).resolve().parents[1] / "datasets" / "reference_logs"


@pytest.mark.explog_logs("datasets/reference_logs")
def test_every_logged_metric_value_recomputes_offline(explog_log: Path) -> None:
    name = explog_log.name
    log = read_log(explog_log)
    assert log.status == "finished" and not log.truncated
    checks = recompute_log(log)
    assert checks, "no viewpoints to check"
    expected = set(SHIPPED_METRICS) if "_all" in name else {log.start.config["method"]}
    assert {c.metric for c in checks} == expected
    for c in checks:
        # Bit for bit on the machine that wrote the log; 1e-9 leaves room for another libm.
        assert c.max_abs_diff <= 1e-9, c
        assert c.yaw_mismatches == 0, c


def test_a_changed_value_is_caught(tmp_path: Path) -> None:
    import dataclasses

    import numpy as np

    log = read_log(LOGS / "env1_I_m_s0.mcap")
    step = log.steps[0]
    values = {k: np.asarray(v).copy() for k, v in step.viewpoints.values.items()}
    values["I_m"][0] += 1e-6
    tampered = dataclasses.replace(
        step, viewpoints=dataclasses.replace(step.viewpoints, values=values)
    )
    bad = dataclasses.replace(log, steps=[tampered])
    assert max(c.max_abs_diff for c in recompute_log(bad)) == pytest.approx(1e-6)


def test_verify_command(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from explog.cli import app

    ok = CliRunner().invoke(app, ["verify", str(LOGS / "two_rooms_PI_m_s0_all.mcap")])
    assert ok.exit_code == 0 and "| PI_m |" in ok.output and ok.output.startswith("ok ")
    foreign = tmp_path / "x.mcap"
    foreign.write_bytes(b"not an mcap file")
    assert CliRunner().invoke(app, ["verify", str(foreign)]).exit_code == 2
