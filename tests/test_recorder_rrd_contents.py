"""What a real run's ``.rrd`` holds (read back with the rerun CLI): a recording named after the
run, the robot as a transform with footprint and camera, the latest scan's beams, the
prediction in colour, unit-bearing plot names; and the same data when rebuilt."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from recorder import replay_to_rrd
from recorder.rrd_writer import LEGEND_H, LEGEND_W, legends, plot_views, recording_identity

RERUN = str(Path(sys.executable).parent / "rerun")


def _rerun(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([RERUN, *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def listed(pi_m_run_dir: Path) -> str:
    """Every chunk with its entity and data columns."""
    out = _rerun("rrd", "print", "--verbose", str(pi_m_run_dir / "run.rrd"))
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.fixture(scope="module")
def printed(pi_m_run_dir: Path) -> str:
    """The chunks' data too."""
    out = _rerun("rrd", "print", "-vvv", str(pi_m_run_dir / "run.rrd"))
    assert out.returncode == 0, out.stderr
    return out.stdout


def _columns(printed: str, entity: str) -> str:
    """The data columns of every chunk of one entity (joined)."""
    lines = [line for line in printed.splitlines() if line.startswith("Chunk(")]
    return " ".join(line for line in lines if f" - {entity} - " in line)


def test_recording_is_named_after_plan_method_and_seed(pi_m_run_dir: Path) -> None:
    from explorer.config import RunConfig
    from explorer.mapping.grid import GridGeometry
    from explorer.records import RunStart

    config = RunConfig(env_path="a/env1.json", method="PI_m", seed=3).to_dict()
    start = RunStart.of(
        config, plan_json="{}", geometry=GridGeometry(0.0, 0.0, 0.1, 4, 4), metrics=("PI_m",)
    )
    from recorder.provenance import run_id

    rid, name = recording_identity(start)
    assert (rid, name) == (f"env1_PI_m_s3_{run_id(start).hex()[:8]}", "env1 PI_m seed 3")
    # other settings: another recording id, the same name
    other = RunStart.of(
        RunConfig(env_path="a/env1.json", method="PI_m", seed=3, score_all=True).to_dict(),
        plan_json="{}",
        geometry=GridGeometry(0.0, 0.0, 0.1, 4, 4),
        metrics=("PI_m",),
    )
    assert recording_identity(other)[0] != rid and recording_identity(other)[1] == name
    # a branch says what it is
    takeover = dataclasses.replace(
        start, provenance={"branch.at_step": "17", "branch.parent_method": "I_n"}
    )
    assert recording_identity(takeover) == (
        f"env1_PI_m_s3_from_I_n_k17_{run_id(start).hex()[:8]}",
        "env1 PI_m seed 3 (I_n until decision 17)",
    )
    swap = dataclasses.replace(
        start,
        provenance={
            "branch.at_step": "5",
            "branch.mode": "swap",
            "branch.config": '{"method": "I_n"}',
        },
    )
    assert recording_identity(swap)[1] == "env1 PI_m seed 3 (decision 5 by I_n)"
    stats = _rerun("rrd", "stats", str(pi_m_run_dir / "run.rrd"))
    assert '"explog", "two_rooms_PI_m_s0_' in stats.stdout


def test_robot_is_a_transform_with_footprint_camera_and_beams(listed: str) -> None:
    robot = _columns(listed, "/world/robot")
    assert "Transform3D:translation" in robot and "Transform3D:quaternion" in robot
    assert "Cylinders3D:radii" in _columns(listed, "/world/robot/footprint")
    camera = _columns(listed, "/world/robot/camera")
    assert "Pinhole:image_from_camera" in camera and "Transform3D:mat3x3" in camera
    assert "LineStrips3D:strips" in _columns(listed, "/world/scan")


def test_prediction_layers_colour_predicted_cells_and_outline_their_areas(
    listed: str, printed: str
) -> None:
    for name in ("mean", "variance"):
        assert "GridMap:data" in _columns(listed, f"/world/prediction/{name}")
    assert "LineStrips3D:strips" in _columns(listed, "/world/prediction/areas")
    # The predicted cells are baked colours (RGBA, color_model 3) on both layers of every step
    # (the map is L, color_model 1), so that they never look like the map's greys.
    maps = printed.count("color_model: 1")
    assert maps > 0 and printed.count("color_model: 3") == 2 * maps


def test_robot_on_the_step_timeline_stands_at_the_decisions(
    listed: str, pi_m_run_dir: Path
) -> None:
    """Every pose goes on sim_time alone, the decisions' poses once more on both timelines, so
    that on the step timeline the robot stands where the step's beams start."""
    from recorder import read_log

    log = read_log(pi_m_run_dir / "run.mcap")
    rows = [
        int(line.split(" with ")[1].split(" rows")[0])
        for line in listed.splitlines()
        if line.startswith("Chunk(") and " - /world/robot - " in line
    ]
    assert sum(rows) == len(log.scans) + 2 * len(log.steps)


def test_plot_titles_are_short_and_name_their_unit_where_it_varies(listed: str) -> None:
    """Titles fit a tab or grid cell (the series names in each plot's legend carry the
    units); the metric plots, one per unit, say theirs."""
    views = plot_views(("nats", "cells"), "PI_m")
    titles = [t for t, _ in views]
    assert all(len(t) <= 16 for t in titles)
    assert "Values [nats]" in titles and "Values [cells]" in titles
    for _, entity in views[:2]:
        assert entity == "/coverage" or entity == "/metrics/nats"
        assert _columns(listed, entity)  # the plots show entities the run logged


def test_every_colour_scale_has_its_legend(listed: str) -> None:
    """A colour bar (image) and its labels for the map, the prediction's mean and variance and
    the viewpoints' values; the values' range labels are logged with the steps."""
    found = {lg.entity for lg in legends()}
    assert found == {"legend/map", "legend/prediction", "legend/variance", "legend/values"}
    for lg in legends():
        assert lg.bar.shape == (LEGEND_H, LEGEND_W, 3) and lg.bar.dtype == np.uint8
        assert len({tuple(c) for c in lg.bar[0]}) > 8  # a ramp, not one colour
        assert lg.title and all(0 <= x <= LEGEND_W for x, _ in lg.ticks)
        assert "Image:buffer" in _columns(listed, f"/{lg.entity}/bar")
        assert "Points2D:labels" in _columns(listed, f"/{lg.entity}/labels")


def test_decision_beams_are_cleared_once_the_robot_moves_on(listed: str) -> None:
    """Between decisions no beam fan hangs at the last decision's pose (sim_time)."""
    assert "Clear:is_recursive" in _columns(listed, "/world/scan")


def test_run_recording_equals_its_replay_and_compare_passes(
    pi_m_run_dir: Path, tmp_path: Path
) -> None:
    again = tmp_path / "again.rrd"
    replay_to_rrd(pi_m_run_dir / "run.mcap", again)
    compare = _rerun("rrd", "compare", "--unordered", str(pi_m_run_dir / "run.rrd"), str(again))
    assert compare.returncode == 0, compare.stdout[-2000:] + compare.stderr[-2000:]
