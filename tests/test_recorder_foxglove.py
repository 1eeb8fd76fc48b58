"""A real run's MCAP as Foxglove reads it: every message of every channel decodes with the
schema stored in the file, and the display channels hold what a viewer needs without set-up
(coloured map, robot frames, prediction grids, field of view, times on the fixed epoch)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.unknown_fields import UnknownFieldSet
from mcap.reader import make_reader

from recorder import read_log, topics
from recorder.codec import UNKNOWN_RGBA
from recorder.display import variance_scale

ROOT = Path(__file__).resolve().parents[1]
U8 = 1  # foxglove.PackedElementField.NumericType.UINT8


@pytest.fixture
def run_dir(pi_m_run_dir: Path) -> Path:
    return pi_m_run_dir


def _decoded(path: Path) -> list[tuple[str, str, int, Any]]:
    """(topic, schema name, log time, message) for every message, decoded with the schema
    records of the file itself (as Foxglove does), not with this package's classes."""
    classes: dict[int, Any] = {}
    out = []
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None and schema.encoding == "protobuf"
            assert channel.message_encoding == "protobuf"
            if schema.id not in classes:
                fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
                pool = descriptor_pool.DescriptorPool()
                for fdp in fds.file:
                    pool.Add(fdp)
                descriptor = pool.FindMessageTypeByName(schema.name)
                classes[schema.id] = message_factory.GetMessageClass(descriptor)
            msg = classes[schema.id].FromString(message.data)
            assert len(UnknownFieldSet(msg)) == 0, channel.topic
            out.append((channel.topic, schema.name, message.log_time, msg))
    return out


def _stamp_ns(msg: Any) -> int:
    stamp = msg.timestamp
    return int(stamp.seconds) * 1_000_000_000 + int(stamp.nanos)


def _cells(grid: Any) -> dict[str, np.ndarray]:
    """Every UINT8 field of a foxglove.Grid as an (rows, cols) array."""
    g = grid
    rows = len(g.data) // g.row_stride
    assert rows * g.row_stride == len(g.data) and g.row_stride == g.column_count * g.cell_stride
    raw = np.frombuffer(g.data, np.uint8).reshape(rows, g.column_count, g.cell_stride)
    return {f.name: raw[..., f.offset] for f in g.fields if f.type == U8}


def test_every_channel_decodes_with_the_foxglove_schemas(run_dir: Path) -> None:
    messages = _decoded(run_dir / "run.mcap")
    seen = {topic: name for topic, name, _, _ in messages}
    assert seen == topics.ALL_SCHEMAS  # every channel (snapshots: the default) decodes
    log = read_log(run_dir / "run.mcap")
    frames = {topics.FRAME_ID, topics.ROBOT_FRAME_ID, topics.SENSOR_FRAME_ID}
    for topic, name, log_time, msg in messages:
        # Simulated time on the fixed epoch: deterministic, and never the wall clock.
        assert topics.EPOCH_NS <= log_time <= topics.EPOCH_NS + int(log.end_time_s * 1e9)
        if not name.startswith("foxglove."):
            continue
        if name == "foxglove.SceneUpdate":
            for entity in msg.entities:
                assert entity.frame_id in frames and _stamp_ns(entity) == log_time, topic
        else:
            assert _stamp_ns(msg) == log_time, topic
        if name in ("foxglove.Grid", "foxglove.PoseInFrame", "foxglove.PosesInFrame"):
            assert msg.frame_id == topics.FRAME_ID


def test_tf_gives_the_robot_and_camera_frames_at_the_scan_rate(run_dir: Path) -> None:
    log = read_log(run_dir / "run.mcap")
    tf = [(t, m) for topic, _, t, m in _decoded(run_dir / "run.mcap") if topic == topics.TF]
    pairs = Counter((m.parent_frame_id, m.child_frame_id) for _, m in tf)
    assert pairs[(topics.FRAME_ID, topics.ROBOT_FRAME_ID)] == len(log.scans) + len(log.steps)
    assert pairs[(topics.ROBOT_FRAME_ID, topics.SENSOR_FRAME_ID)] == len(log.steps)
    robot = {t: m for t, m in tf if m.child_frame_id == topics.ROBOT_FRAME_ID}
    for scan in log.scans:
        m = robot[topics.EPOCH_NS + round(scan.sim_time_s * 1e9)]
        assert (m.translation.x, m.translation.y) == (scan.pose.x_m, scan.pose.y_m)
        yaw = 2 * np.arctan2(m.rotation.z, m.rotation.w)
        assert np.isclose(np.cos(yaw - scan.pose.yaw_rad), 1.0)


def test_map_is_coloured_and_unknown_is_distinguishable(run_dir: Path) -> None:
    log = read_log(run_dir / "run.mcap")
    grids = [m for topic, _, _, m in _decoded(run_dir / "run.mcap") if topic == topics.MAP]
    for grid, step in zip(grids, log.steps, strict=True):
        names = [f.name for f in grid.fields]
        assert names == list(topics.MAP_FIELDS)  # red/green/blue/alpha: Foxglove colours by them
        cells = _cells(grid)
        rgba = np.dstack([cells[c] for c in ("red", "green", "blue", "alpha")])
        unknown = ~step.observed
        assert (rgba[unknown] == UNKNOWN_RGBA).all()
        known = rgba[~unknown]
        assert (known[:, 0] == known[:, 1]).all() and (known[:, 3] == 255).all()  # greys
        assert not (known[:, :3] == UNKNOWN_RGBA[:3]).all(axis=1).any()
        p = 1 / (1 + np.exp(-step.log_odds.astype(np.float64)))
        free, occupied = step.observed & (p < 0.3), step.observed & (p > 0.7)
        assert rgba[free][:, 0].min() > rgba[occupied][:, 0].max()  # free light, walls dark


def test_prediction_grids_show_the_prediction_map(run_dir: Path) -> None:
    from explorer.metrics.prediction_map import prediction_layers
    from explorer.metrics.scoring import MapLayers

    log = read_log(run_dir / "run.mcap")
    by_topic: dict[str, list[Any]] = {topics.PRED_MEAN: [], topics.PRED_VARIANCE: []}
    for topic, _, _, m in _decoded(run_dir / "run.mcap"):
        if topic in by_topic:
            by_topic[topic].append(m)
    steps = [s for s in log.steps if s.prediction is not None]
    assert steps and len(by_topic[topics.PRED_MEAN]) == len(steps)
    g = log.start.geometry
    drawn = 0
    for step, mean_grid, var_grid in zip(
        steps, by_topic[topics.PRED_MEAN], by_topic[topics.PRED_VARIANCE], strict=True
    ):
        assert step.prediction is not None
        base = MapLayers.from_map(step.log_odds, step.observed)
        pred, var = prediction_layers(base.prob, base.unknown, step.prediction)
        for grid, field, exact, step_size in (
            (mean_grid, "occupancy_pct", 100.0 * pred, 2),
            (var_grid, "variance_log", 252.0 * variance_scale(var), 4),  # log10, 64 levels
        ):
            cells = _cells(grid)
            i0 = round((grid.pose.position.y - g.origin_y_m) / g.resolution_m)
            j0 = round((grid.pose.position.x - g.origin_x_m) / g.resolution_m)
            rows, cols = cells[field].shape
            window = exact[i0 : i0 + rows, j0 : j0 + cols]
            shown = cells["alpha"] > 0
            differs = (pred != base.prob)[i0 : i0 + rows, j0 : j0 + cols]
            assert not (differs & ~shown).any()  # every predicted cell is drawn
            error = np.abs(cells[field][shown] - window[shown])
            assert error.max(initial=0.0) <= step_size / 2 + 1e-6
            drawn += int(shown.sum())
    assert drawn > 0


def test_fov_and_footprint_follow_the_robot_frames(run_dir: Path) -> None:
    config = dict(read_log(run_dir / "run.mcap").start.config)
    fov = [m for topic, _, _, m in _decoded(run_dir / "run.mcap") if topic == topics.FOV]
    assert fov
    entities = {e.id: e for e in fov[-1].entities}
    wedge, body = entities["fov"], entities["footprint"]
    assert wedge.frame_id == topics.SENSOR_FRAME_ID and wedge.frame_locked
    assert body.frame_id == topics.ROBOT_FRAME_ID and body.frame_locked
    assert body.cylinders[0].size.x == pytest.approx(2 * config["robot"]["radius_m"])
    reach = max(np.hypot(p.x, p.y) for p in wedge.lines[0].points)
    assert reach == pytest.approx(config["sensor"]["max_range_m"], rel=1e-6)
    angles = [np.arctan2(p.y, p.x) for p in wedge.lines[0].points if np.hypot(p.x, p.y) > 0]
    assert max(angles) - min(angles) == pytest.approx(config["sensor"]["fov_rad"], rel=1e-6)


def test_foxglove_layout_ships_and_names_logged_topics() -> None:
    layout = json.loads((ROOT / "docs" / "foxglove_layout.json").read_text())
    text = json.dumps(layout)
    for topic in (
        topics.MAP,
        topics.PRED_MEAN,
        topics.PRED_VARIANCE,
        topics.FOV,
        topics.LASER_SCAN,
        topics.PRED_AREAS,
    ):
        assert f'"{topic}"' in text
    assert "/explog/scan.coverage" in text  # the coverage plot
    assert "Foxglove layout" in (ROOT / "README.md").read_text()


def test_decision_scans_are_laser_scans_from_the_camera(run_dir: Path) -> None:
    log = read_log(run_dir / "run.mcap")
    config = dict(log.start.config)
    scans = [m for topic, _, _, m in _decoded(run_dir / "run.mcap") if topic == topics.LASER_SCAN]
    with_ranges = [s for s in log.steps if s.scan_ranges_m is not None]
    assert scans and len(scans) == len(with_ranges)
    fov = config["sensor"]["fov_rad"]
    for msg, step in zip(scans, with_ranges, strict=True):
        assert msg.frame_id == topics.SENSOR_FRAME_ID
        n = len(step.scan_ranges_m)
        assert len(msg.ranges) == n
        # beam k at -fov/2 + (k + 0.5) fov/n: first and last beam centres
        assert msg.start_angle == pytest.approx(-fov / 2 + 0.5 * fov / n)
        assert msg.end_angle == pytest.approx(fov / 2 - 0.5 * fov / n)
        exact = np.asarray(step.scan_ranges_m, dtype=np.float64)
        got = np.asarray(msg.ranges)
        hit = np.isfinite(exact)
        assert np.all(np.isinf(got[~hit])) and np.allclose(got[hit], exact[hit], rtol=1e-6)


def test_predicted_areas_are_outlined_per_frontier(run_dir: Path) -> None:
    """A PI run's /prediction/areas: at every step with a prediction one entity with a closed
    line strip per frontier around its A x A predicted area (clipped to the map), in the
    frontier's colour, replacing the previous step's."""
    from recorder.display import PALETTE

    log = read_log(run_dir / "run.mcap")
    assert log.channels[topics.PRED_AREAS].schema_name == "foxglove.SceneUpdate"
    decoded = _decoded(run_dir / "run.mcap")
    areas = [(t, m) for topic, _, t, m in decoded if topic == topics.PRED_AREAS]
    steps = [s for s in log.steps if s.prediction is not None]
    assert len(areas) == len(steps) > 0
    g = log.start.geometry
    h, w = g.shape
    for (t, msg), step in zip(areas, steps, strict=True):
        assert _stamp_ns(msg.entities[0]) == t == topics.EPOCH_NS + round(step.sim_time_s * 1e9)
        assert [d.type for d in msg.deletions] == [1]
        (entity,) = msg.entities
        assert entity.frame_id == topics.FRAME_ID
        assert len(entity.lines) == len(step.prediction.offsets_ij) == step.frontiers.count
        area = step.prediction.mean.shape[1]
        for f, (line, (i0, j0)) in enumerate(
            zip(entity.lines, step.prediction.offsets_ij, strict=True)
        ):
            assert line.type == 0 and len(line.points) == 5  # LINE_STRIP, closed
            assert (line.points[0].x, line.points[0].y) == (line.points[4].x, line.points[4].y)
            xs = [p.x for p in line.points]
            ys = [p.y for p in line.points]
            c0, c1 = max(int(j0), 0), min(int(j0) + area, w)
            r0, r1 = max(int(i0), 0), min(int(i0) + area, h)
            res = g.resolution_m
            assert min(xs) == pytest.approx(g.origin_x_m + c0 * res, abs=1e-5)
            assert max(xs) == pytest.approx(g.origin_x_m + c1 * res, abs=1e-5)
            assert min(ys) == pytest.approx(g.origin_y_m + r0 * res, abs=1e-5)
            assert max(ys) == pytest.approx(g.origin_y_m + r1 * res, abs=1e-5)
            rgb = PALETTE[f % len(PALETTE)]
            assert (line.color.r, line.color.g, line.color.b) == pytest.approx(rgb, abs=1e-6)
