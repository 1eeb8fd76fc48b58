"""Bulk wire encoding equals one-by-one protobuf construction; display helpers."""

from __future__ import annotations

import math

import numpy as np
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from explorer.records import StepRecord
from recorder import display, schema, wire
from tests.recorder_fixtures import GEOMETRY, make_run


def test_layout_bytes_parse_to_the_messages_built_one_by_one() -> None:
    rng = np.random.default_rng(0)
    n = 17
    x, y, yaw = rng.normal(size=n), rng.normal(size=n), rng.uniform(-3, 3, n)
    rgb = rng.random((n, 3))
    layout = wire.Layout(
        7,
        [
            (
                1,
                [
                    (1, [(1, "x"), (2, "y"), (3, "z")]),
                    (2, [(1, "qx"), (2, "qy"), (3, "qz"), (4, "qw")]),
                ],
            ),
            (2, "sl"),
            (3, "sd"),
            (4, "hl"),
            (5, "hd"),
            (6, [(1, "r"), (2, "g"), (3, "b"), (4, "a")]),
        ],
    )
    fast = SceneEntity()
    fast.MergeFromString(
        layout.encode(
            n,
            x=x,
            y=y,
            z=0.5,
            qx=0.0,
            qy=0.0,
            qz=np.sin(yaw / 2),
            qw=np.cos(yaw / 2),
            sl=0.25,
            sd=0.0,  # zeros are written too, and still read as zeros
            hl=0.1,
            hd=0.08,
            r=rgb[:, 0],
            g=rgb[:, 1],
            b=rgb[:, 2],
            a=1.0,
        )
    )
    slow = SceneEntity()
    for k in range(n):
        a = slow.arrows.add(shaft_length=0.25, shaft_diameter=0.0, head_length=0.1)
        a.head_diameter = 0.08
        a.pose.position.x, a.pose.position.y, a.pose.position.z = x[k], y[k], 0.5
        a.pose.orientation.SetInParent()
        a.pose.orientation.z, a.pose.orientation.w = math.sin(yaw[k] / 2), math.cos(yaw[k] / 2)
        a.color.r, a.color.g, a.color.b, a.color.a = rgb[k, 0], rgb[k, 1], rgb[k, 2], 1.0
    assert fast == slow
    assert wire.Layout(5, [(1, "x")]).encode(0, x=np.zeros(0)) == b""


def test_scan_and_pose_bytes_parse_to_their_values() -> None:
    scan = schema.Scan.FromString(wire.scan_bytes(12, 3.25, -1.5, 0.0, -0.0, 0.75))
    assert (scan.step, scan.sim_time_s, scan.coverage) == (12, 3.25, 0.75)
    assert (scan.pose.x_m, scan.pose.y_m, scan.pose.yaw_rad) == (-1.5, 0.0, 0.0)
    assert math.copysign(1.0, scan.pose.yaw_rad) == -1.0  # -0.0 kept
    pose = PoseInFrame.FromString(wire.pose_in_frame_bytes(7_250_000_000, "map", 0.0, 2.0, math.pi))
    assert (pose.timestamp.seconds, pose.timestamp.nanos, pose.frame_id) == (7, 250_000_000, "map")
    assert pose.pose.HasField("position") and pose.pose.position.y == 2.0
    assert math.isclose(pose.pose.orientation.z, 1.0) and abs(pose.pose.orientation.w) < 1e-15


def test_scene_messages_hold_every_cell_and_viewpoint() -> None:
    step = next(r for r in make_run(1) if isinstance(r, StepRecord) and r.viewpoints.count)
    frontiers = display.frontiers_message(step, GEOMETRY, 5)
    (entity,) = frontiers.entities
    assert (
        len(entity.lines[0].points)
        == len(entity.lines[0].colors)
        == 2 * len(step.frontiers.cells_ij)
    )
    assert len(entity.spheres) == step.frontiers.count
    i, j = step.frontiers.cells_ij[0]
    cx, cy = GEOMETRY.cell_center_m(int(i), int(j))
    p0, p1 = entity.lines[0].points[0], entity.lines[0].points[1]
    assert math.isclose((p0.x + p1.x) / 2, cx, abs_tol=1e-6) and math.isclose(
        p0.y, cy, abs_tol=1e-6
    )
    viewpoints = display.viewpoints_message(step, "I_m", 8, 5)
    assert isinstance(viewpoints, SceneUpdate)
    arrows = viewpoints.entities[0].arrows
    assert len(arrows) == step.viewpoints.count
    k = int(np.argmax(step.viewpoints.values["I_m"]))
    yaw = 2 * math.pi * int(step.viewpoints.yaw_index["I_m"][k]) / 8
    assert math.isclose(arrows[k].pose.orientation.z, math.sin(yaw / 2), abs_tol=1e-6)
    assert arrows[k].color.r > 0.9  # the best value is at the yellow end of the ramp
    assert [e.id for e in viewpoints.entities] == ["viewpoints", "goal"]


def test_value_colors_span_the_ramp() -> None:
    c = display.value_colors(np.array([0.0, 5.0, 10.0]))
    assert np.allclose(c[0], [0.267, 0.005, 0.329]) and np.allclose(c[2], [0.993, 0.906, 0.144])
    assert np.allclose(
        display.value_colors(np.array([3.0, 3.0])), display.value_colors(np.array([0, 2, 4.0]))[1]
    )
    assert display.value_colors(np.zeros(0)).shape == (0, 3)
