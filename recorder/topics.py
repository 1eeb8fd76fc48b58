"""Stable names of everything in an explog MCAP file (the table in recorder/README.md).

Every message is protobuf. Log time = publish time = :data:`EPOCH_NS` + simulated time in
integer nanoseconds (never the wall clock), so the same configuration and seed give the same
messages; only ``TIMING`` carries wall-clock values and is left out of the determinism digest.
``sequence`` is the decision step index on the step-scoped channels, so a reader can pair a
step's messages without relying on order.
"""

from __future__ import annotations

LIBRARY = "explog-recorder"
"""The MCAP header's library string: fixed, so that it never differs between runs."""
PROFILE = ""
"""No MCAP well-known profile applies (not ROS)."""
METADATA_NAME = "explog"
"""Name of the MCAP metadata record written first: only ``record_schema_version`` and the
names of the attachments (metadata records carry no CRC, so nothing is trusted from it)."""
RUN_ATTACHMENT = "explog/run.json"
"""CRC-covered attachment: configuration, plan, geometry, metrics, inputs' sha256."""
PROVENANCE_ATTACHMENT = "explog/provenance.json"
"""CRC-covered attachment: git commit, package versions, CPU, platform, caller's extras."""
ATTACHMENTS = (RUN_ATTACHMENT, PROVENANCE_ATTACHMENT)
ATTACHMENT_MEDIA_TYPE = "application/json"
FRAME_ID = "map"
"""World frame of the foxglove messages: x right, y up, metres."""
ROBOT_FRAME_ID = "base_link"
"""The robot body: origin at its centre, x forward (``/tf`` gives map -> base_link)."""
SENSOR_FRAME_ID = "camera_link"
"""The depth camera: at the robot's centre, looking along x (base_link -> camera_link)."""

EPOCH_NS = 946_684_800 * 1_000_000_000
"""Log time of simulated time 0: 2000-01-01T00:00:00Z. Fixed, so that log times are
deterministic; a viewer's clock shows that date plus the simulated time. Logs of record
schema 1.0 used epoch 0 (1970-01-01)."""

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
TF = "/tf"
FOV = "/robot/fov"
PRED_MEAN = "/prediction/mean"
PRED_VARIANCE = "/prediction/variance"
LASER_SCAN = "/scan"
PRED_AREAS = "/prediction/areas"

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
    TF: "foxglove.FrameTransform",
    FOV: "foxglove.SceneUpdate",
    PRED_MEAN: "foxglove.Grid",
    PRED_VARIANCE: "foxglove.Grid",
    LASER_SCAN: "foxglove.LaserScan",  # schema 2.1 on; last, so earlier channel ids stay
    PRED_AREAS: "foxglove.SceneUpdate",  # schema 2.2 on
}
"""Topic -> protobuf full name, in channel registration order (channel id = position + 1)."""

SNAPSHOT = "/explog/snapshot"
OPTIONAL_SCHEMAS: dict[str, str] = {SNAPSHOT: "explog.Snapshot"}
"""Channels a log holds only when its run wrote them (state snapshots: ``explog run
--snapshots``, the default): registered with the first message, after every channel of
:data:`SCHEMAS` (so the snapshot channel id is ``len(SCHEMAS) + 1``). A log without them
reads the same; readers that predate them skip the channel as a foreign one."""
ALL_SCHEMAS: dict[str, str] = {**SCHEMAS, **OPTIONAL_SCHEMAS}

NONDETERMINISTIC = frozenset({TIMING})
"""Topics whose payloads hold wall-clock values."""

MAP_VALUE_FIELDS = ("log_odds", "observed")
"""The lossless fields of each /map cell: the log-odds (FLOAT32, or FLOAT64 if the map is
float64) at offset 0, then the observed flag (UINT8, 0 or 1)."""
MAP_FIELDS = (*MAP_VALUE_FIELDS, "red", "green", "blue", "alpha")
"""Every /map cell field: the value fields, then the display colour (UINT8 each, ROS map
colours), which Foxglove's grid renderer picks up by these names."""
