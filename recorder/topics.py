"""Stable names of everything in an explog MCAP file (the table in recorder/README.md).

Every message is protobuf. Log time = publish time = simulated time in integer nanoseconds,
so the same configuration and seed give the same messages; only ``TIMING`` carries wall-clock
values and is left out of the determinism digest. ``sequence`` is the decision step index on
the step-scoped channels, so a reader can pair a step's messages without relying on order.
"""

from __future__ import annotations

LIBRARY = "explog-recorder"
"""The MCAP header's library string: fixed, so that it never differs between runs."""
PROFILE = ""
"""No MCAP well-known profile applies (not ROS)."""
METADATA_NAME = "explog"
"""Name of the MCAP metadata record written first (configuration, plan, versions, ...)."""
FRAME_ID = "map"
"""Frame of every foxglove message: the world frame, x right, y up, metres."""

STEP = "/explog/step"
SCAN = "/explog/scan"
PREDICTION = "/explog/prediction"
TIMING = "/explog/timing"
STATUS = "/explog/status"
MAP = "/map"
POSE = "/robot/pose"
PATH = "/planner/path"
FRONTIERS = "/planner/frontiers"
VIEWPOINTS = "/planner/viewpoints"

SCHEMAS: dict[str, str] = {
    STEP: "explog.Step",
    SCAN: "explog.Scan",
    PREDICTION: "explog.Prediction",
    TIMING: "explog.Timing",
    STATUS: "explog.Status",
    MAP: "foxglove.Grid",
    POSE: "foxglove.PoseInFrame",
    PATH: "foxglove.PosesInFrame",
    FRONTIERS: "foxglove.SceneUpdate",
    VIEWPOINTS: "foxglove.SceneUpdate",
}
"""Topic -> protobuf full name, in channel registration order (channel id = position + 1)."""

NONDETERMINISTIC = frozenset({TIMING})
"""Topics whose payloads hold wall-clock values."""

MAP_FIELDS = ("log_odds", "observed")
"""Fields of each /map cell: the log-odds (FLOAT32, or FLOAT64 if the map is float64) at offset 0,
then the observed flag (UINT8, 0 or 1)."""
