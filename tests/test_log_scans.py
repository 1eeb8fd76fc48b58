"""Opt-in ranges of every 10 Hz scan (issue 25): ``sensor.log_all_scans`` / ``--log-scans``.

Off (the default) the log is what it was: the same configuration dict and hash, ``/scan`` at
the decision steps only, no ranges in ``/explog/scan``. On, the run is the same (same steps,
same poses) and every scan carries its ranges: ``/explog/scan`` losslessly, a ``/scan``
LaserScan at the scan's time, and the Rerun recording's beams on ``sim_time`` at the scan's
time (so that they start at that scan's pose)."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from explog.service import build_config, run_experiment
from explorer.config import RunConfig
from recorder import read_log, topics
from tests.test_recorder_foxglove import _decoded, _stamp_ns

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[bool, Path]:
    """The same short I_m run without and with every scan's ranges (MCAP + .rrd)."""
    out = {}
    for on in (False, True):
        config = build_config(
            DATA / "two_rooms.json", "I_m", 0, planner__time_cap_s=8.0, sensor__log_all_scans=on
        )
        folder = tmp_path_factory.mktemp(f"scans_{on}")
        run_experiment(config, folder, rrd=True, background=False)
        out[on] = folder / "run.mcap"
    return out


def test_the_default_configuration_and_log_are_unchanged(runs: dict[bool, Path]) -> None:
    default = RunConfig(env_path="x.json")
    assert "log_all_scans" not in default.to_dict()["sensor"]  # same dict, same hash
    assert RunConfig.from_dict(default.to_dict()) == default
    log = read_log(runs[False])
    assert "log_all_scans" not in log.start.config["sensor"]
    assert all(s.ranges_m is None for s in log.scans)
    assert log.channels[topics.LASER_SCAN].message_count == len(log.steps)
    on = read_log(runs[True])
    assert on.start.config["sensor"]["log_all_scans"] is True
    # The option changes the log, not the run: the same steps, scans and status.
    assert on.scans == log.scans and on.summary is not None and log.summary is not None
    assert on.summary.coverage == log.summary.coverage
    assert [s.pose for s in on.steps] == [s.pose for s in log.steps]
    for a, b in zip(on.steps, log.steps, strict=True):
        np.testing.assert_array_equal(a.log_odds, b.log_odds)
    # Off, every channel but the ones the option adds to holds the same messages.
    plain = Counter((t, m.SerializeToString()) for t, _, _, m in _decoded(runs[False]))
    more = Counter((t, m.SerializeToString()) for t, _, _, m in _decoded(runs[True]))
    # (the run id in /explog/step, /explog/status and /explog/snapshot hashes the configuration)
    added = {topics.SCAN, topics.LASER_SCAN, topics.TF, topics.STEP, topics.STATUS, topics.SNAPSHOT}
    added |= topics.NONDETERMINISTIC
    assert {k: v for k, v in plain.items() if k[0] not in added} == {
        k: v for k, v in more.items() if k[0] not in added
    }


def test_every_scan_carries_its_ranges_and_decodes(runs: dict[bool, Path]) -> None:
    log = read_log(runs[True])
    n_beams = log.start.config["sensor"]["n_beams"]
    assert log.scans and all(
        s.ranges_m is not None and s.ranges_m.shape == (n_beams,) for s in log.scans
    )
    lasers = [(t, m) for topic, _, t, m in _decoded(runs[True]) if topic == topics.LASER_SCAN]
    assert len(lasers) == len(log.scans)  # one per scan: a step's scan is its last scan's
    by_time = {}
    for (t, msg), scan in zip(lasers, log.scans, strict=True):
        assert t == _stamp_ns(msg) == topics.EPOCH_NS + round(scan.sim_time_s * 1e9)
        assert msg.frame_id == topics.SENSOR_FRAME_ID
        shown = np.where(np.isnan(scan.ranges_m), np.inf, scan.ranges_m).astype(np.float32)
        np.testing.assert_array_equal(np.asarray(msg.ranges, np.float32), shown)
        by_time[scan.sim_time_s] = scan.ranges_m
    for step in log.steps:  # the decision step's beams are its time's scan
        np.testing.assert_array_equal(step.scan_ranges_m, by_time[step.sim_time_s])
    camera = [
        m
        for topic, _, t, m in _decoded(runs[True])
        if topic == topics.TF and m.child_frame_id == topics.SENSOR_FRAME_ID
    ]
    assert _stamp_ns(camera[0]) == topics.EPOCH_NS + round(log.scans[0].sim_time_s * 1e9)


def test_rerun_draws_every_scan_at_its_time(runs: dict[bool, Path]) -> None:
    rerun = str(Path(sys.executable).parent / "rerun")
    rows = {}
    for on, path in runs.items():
        out = subprocess.run(
            [rerun, "rrd", "print", "--verbose", str(path.with_suffix(".rrd"))],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert out.returncode == 0, out.stderr
        rows[on] = sum(
            int(line.split(" with ")[1].split(" rows")[0])
            for line in out.stdout.splitlines()
            if line.startswith("Chunk(")
            and " - /world/scan - " in line
            and "LineStrips3D:strips" in line
        )
    log = read_log(runs[True])
    assert rows[False] == len(log.steps)
    assert rows[True] == len(log.scans) + len(log.steps)


def test_the_run_flag_and_the_ros2_bag(runs: dict[bool, Path], tmp_path: Path) -> None:
    from explog.runargs import parse_run_args
    from recorder.ros2 import export_ros2_bag

    args = parse_run_args(["--env", "x.json", "--out", str(tmp_path), "--log-scans"])
    assert args.config.sensor.log_all_scans is True
    bag = export_ros2_bag(runs[True], tmp_path / "bag")
    assert bag.messages["/scan"] == len(read_log(runs[True]).scans)
