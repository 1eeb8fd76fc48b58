"""The pymunk world: segment-query depth camera and a robot body that walls stop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from explorer.config import RobotConfig, SensorConfig
from explorer.records import Pose2D
from explorer.world.physics import World

BOX = np.array([[0, 0, 4, 0], [4, 0, 4, 3], [4, 3, 0, 3], [0, 3, 0, 0]], np.float64)


def _world(pose: Pose2D, noise: float = 0.0, seed: int = 0) -> World:
    return World(
        BOX,
        robot=RobotConfig(),
        sensor=SensorConfig(range_noise_std_m=noise, wall_model="segment"),
        start=pose,
        noise_rng=np.random.default_rng(seed),
    )


def test_scan_measures_distance_to_walls() -> None:
    w = _world(Pose2D(1.0, 1.5, 0.0))
    scan = w.scan()
    assert scan.hits.all()
    # From (1, 1.5) facing +x: the wall x = 4 is 3 m ahead, the side walls 1.5 m aside.
    a = scan.angles_rad
    expected = np.minimum(3.0 / np.cos(a), 1.5 / np.abs(np.sin(a)))
    np.testing.assert_allclose(scan.ranges_m, expected, atol=1e-9)
    assert len(scan.angles_rad) == 90


def test_far_walls_give_max_range_readings() -> None:
    w = World(
        np.array([[10.0, -5.0, 10.0, 5.0]]),
        robot=RobotConfig(),
        sensor=SensorConfig(range_noise_std_m=0.0, wall_model="segment"),
        start=Pose2D(0.0, 0.0, 0.0),
        noise_rng=np.random.default_rng(0),
    )
    scan = w.scan()
    assert not scan.hits.any() and (scan.ranges_m == 5.0).all()


def test_range_noise_is_gaussian_and_seeded() -> None:
    a = np.concatenate([_world(Pose2D(1, 1.5, 0), 0.02, 1).scan().ranges_m for _ in range(1)])
    b = _world(Pose2D(1, 1.5, 0), 0.02, 1).scan().ranges_m
    np.testing.assert_array_equal(a, b)
    w = _world(Pose2D(1.0, 1.5, 0.0), noise=0.02, seed=3)
    a = w.scan().angles_rad
    clean = np.minimum(3.0 / np.cos(a), 1.5 / np.abs(np.sin(a)))
    errors = np.concatenate([w.scan().ranges_m - clean for _ in range(50)])
    assert abs(errors.mean()) < 0.002 and errors.std() == pytest.approx(0.02, rel=0.1)


def test_walls_stop_the_robot_body() -> None:
    w = _world(Pose2D(1.0, 1.5, 0.0))
    for _ in range(100):  # drive at 0.5 m/s toward x = 4 for 10 s
        w.advance(0.5, 0.0, 0.0, 0.1)
    x = w.pose.x_m
    # Velocity commands re-issued every 0.1 s sink the body at most one substep (1.25 cm) + slop.
    assert 4.0 - 0.2 - 0.01 <= x <= 4.0 - 0.2 + 0.02
    w.advance(0.0, 0.0, 1.0, math.pi / 2)
    assert w.pose.yaw_rad == pytest.approx(math.pi / 2)


def test_direct_segment_queries_match_pymunk_api_bit_for_bit() -> None:
    """The cffi fast path of World.scan (segment walls) is what Space.segment_query_first gives."""
    from explorer.world.floorplan import load_plan

    plan = load_plan("datasets/environments/env3.json")
    rng = np.random.default_rng(3)
    fast = World(
        plan.segments(),
        robot=RobotConfig(),
        sensor=SensorConfig(wall_model="segment"),
        start=Pose2D(0.0, 0.0, 0.0),
        noise_rng=np.random.default_rng(11),
    )
    slow = World(
        plan.segments(),
        robot=RobotConfig(),
        sensor=SensorConfig(wall_model="segment"),
        start=Pose2D(0.0, 0.0, 0.0),
        noise_rng=np.random.default_rng(11),
    )
    hit_any = 0
    for _ in range(40):
        x, y = rng.uniform(0.0, 18.0), rng.uniform(0.0, 20.0)
        yaw = rng.uniform(-math.pi, math.pi)
        for w in (fast, slow):
            w.body.position = (x, y)
            w.yaw_rad = yaw
        a, b = fast.scan(direct=True), slow.scan(direct=False)
        assert a.ranges_m.tobytes() == b.ranges_m.tobytes()
        assert np.array_equal(a.hits, b.hits)
        hit_any += int(a.hits.sum())
    assert hit_any > 0
