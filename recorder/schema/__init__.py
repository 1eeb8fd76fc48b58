"""The project's own protobuf schema (package ``explog``), built in code.

The messages are declared once, in :data:`MESSAGES`, and turned into a ``FileDescriptorProto``
at import time; message classes come from a private descriptor pool. No ``protoc`` and no
generated ``_pb2.py``, so the schema does not depend on the protobuf runtime's gencode version.
``recorder/schema/explog.proto`` is the same schema as text, for readers of the MCAP files
(Foxglove, ``rerun mcap convert``, other languages). Regenerate it after any change with::

    .venv/bin/python -m recorder.schema > recorder/schema/explog.proto

and a test checks that the committed file matches. Compatible changes (new fields, new
messages) bump the minor of ``explorer.records.RECORD_SCHEMA_VERSION``; anything else bumps
the major, which readers refuse.
"""

from __future__ import annotations

from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

PACKAGE = "explog"
FILE_NAME = "explog.proto"

_F = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    "double": _F.TYPE_DOUBLE,
    "int64": _F.TYPE_INT64,
    "uint64": _F.TYPE_UINT64,
    "string": _F.TYPE_STRING,
    "bytes": _F.TYPE_BYTES,
    "bool": _F.TYPE_BOOL,
}

# (message name, comment, fields); a field is (type, name, number, comment), a type starting
# with "repeated " is a repeated field, a capitalised type is another message of this file.
MESSAGES: tuple[tuple[str, str, tuple[tuple[str, str, int, str], ...]], ...] = (
    (
        "Array",
        "A numpy array, lossless: raw bytes in the dtype's little-endian layout, C order.",
        (
            ("string", "dtype", 1, "numpy dtype string, e.g. '<f8', '<i4', '|i1'"),
            ("repeated uint64", "shape", 2, ""),
            ("bytes", "data", 3, "numpy tobytes() of the little-endian array"),
        ),
    ),
    (
        "Pose2D",
        "Robot pose in the world (map) frame.",
        (
            ("double", "x_m", 1, ""),
            ("double", "y_m", 2, ""),
            ("double", "yaw_rad", 3, ""),
        ),
    ),
    (
        "MetricValues",
        "One metric's best value and best yaw index at every viewpoint position.",
        (
            ("string", "metric", 1, "e.g. 'I_m'"),
            ("Array", "values", 2, "(V,) float64; absent if the record had none"),
            ("Array", "yaw_index", 3, "(V,) int8; absent if the record had none"),
        ),
    ),
    (
        "Goal",
        "The chosen viewpoint of the goal frontier.",
        (
            ("int64", "frontier_index", 1, ""),
            ("int64", "viewpoint_index", 2, "index into the step's viewpoints"),
            ("Pose2D", "pose", 3, ""),
            ("double", "information", 4, "I(V_i) under the run's method"),
            ("double", "path_cost_m", 5, ""),
            ("double", "utility", 6, "I * exp(-lambda * cost)"),
        ),
    ),
    (
        "Step",
        "One decision step (topic /explog/step). The map is the /map message of the same step.",
        (
            ("int64", "step", 1, ""),
            ("double", "sim_time_s", 2, "exact; the MCAP log time is this in integer ns"),
            ("double", "coverage", 3, ""),
            ("Pose2D", "pose", 4, ""),
            ("Array", "frontier_cells_ij", 5, "(N, 2) int32"),
            ("Array", "frontier_offsets", 6, "(F + 1,) int64"),
            ("Array", "frontier_centroids_ij", 7, "(F, 2) float64"),
            ("Array", "viewpoint_xy_m", 8, "(V, 2) float64"),
            ("Array", "viewpoint_frontier_index", 9, "(V,) int32"),
            ("repeated MetricValues", "metrics", 10, "in the record's metric order"),
            ("Goal", "goal", 11, "absent on the final step"),
            ("Array", "path_xy_m", 12, "(P, 2) float64"),
            ("bool", "has_prediction", 13, "a /explog/prediction message belongs to this step"),
            (
                "Array",
                "scan_ranges_m",
                14,
                "(B,) float64 ranges of the latest scan's beams, NaN = no return; absent if "
                "not recorded (schema 1.0 and 1.1)",
            ),
            (
                "string",
                "previous_goal_end",
                15,
                "reached, cleared, shrunk, unseen, given_up, blocked, stuck",
            ),
            ("bool", "relaxed_clearance", 16, "goal planned with the relaxed clearance"),
            (
                "bytes",
                "run_id",
                17,
                "the run's id (recorder.provenance.run_id; schema 2.1 on): ties the step to "
                "the run description",
            ),
        ),
    ),
    (
        "Scan",
        "One scan (topic /explog/scan, 10 Hz of simulated time).",
        (
            ("int64", "step", 1, "decision step being executed"),
            ("double", "sim_time_s", 2, ""),
            ("Pose2D", "pose", 3, ""),
            ("double", "coverage", 4, ""),
            (
                "Array",
                "ranges_m",
                5,
                "(B,) float64 beam ranges, NaN: no return (only with sensor.log_all_scans; "
                "schema 2.2 on)",
            ),
        ),
    ),
    (
        "Prediction",
        "Network prediction at each frontier (topic /explog/prediction).",
        (
            ("int64", "step", 1, ""),
            ("Array", "offsets_ij", 2, "(F, 2) int32, map (row, col) of each patch's [0, 0]"),
            ("Array", "mean", 3, "schema 1.0 logs only: (F, A, A) float32 whole patches"),
            ("Array", "variance", 4, "schema 1.0 logs only: (F, A, A) float32 whole patches"),
            ("int64", "area", 5, "A, the side of each square patch in cells"),
            (
                "bytes",
                "kept_mean",
                6,
                "float32 mean at the kept cells (patch by patch, row-major; kept = inside the "
                "map and unknown in this step's /map), byte-shuffled: byte 0 of every value, "
                "then byte 1, 2, 3 (little-endian)",
            ),
            ("bytes", "kept_variance", 7, "float32 variance at the kept cells, as kept_mean"),
        ),
    ),
    (
        "TimingEntry",
        "",
        (
            ("string", "name", 1, ""),
            ("double", "seconds", 2, "wall clock"),
        ),
    ),
    (
        "Timing",
        "Wall-clock compute timings (topic /explog/timing); not covered by determinism.",
        (
            ("int64", "step", 1, "decision step, or -1 for the whole run (wall_time_s)"),
            ("repeated TimingEntry", "entries", 2, "in the record's order"),
        ),
    ),
    (
        "Status",
        "How the run ended (topic /explog/status, once, last).",
        (
            ("string", "status", 1, "finished, capped, stalled or interrupted"),
            ("double", "exploration_time_s", 2, "simulated"),
            ("double", "coverage", 3, ""),
            ("int64", "decision_steps", 4, ""),
            ("double", "path_length_m", 5, ""),
            (
                "string",
                "termination",
                6,
                "complete, no_viewpoint, given_up, time_cap, signal, frontier_size",
            ),
            ("string", "termination_detail", 7, "one line"),
            ("int64", "frontiers_left", 8, ""),
            ("int64", "frontier_cells_left", 9, ""),
            ("double", "time_to_90_s", 10, "NaN: coverage never reached 90%"),
            ("double", "time_to_95_s", 11, "NaN: never reached"),
            ("double", "time_to_99_s", 12, "NaN: never reached"),
            ("double", "time_after_95_s", 13, "NaN: never reached"),
            ("double", "time_after_99_s", 14, "NaN: never reached"),
            ("double", "distance_after_95_m", 15, "NaN: never reached"),
            ("double", "distance_after_99_m", 16, "NaN: never reached"),
            ("int64", "decisions_after_99", 17, "goals chosen at coverage >= 99%"),
            ("bytes", "run_id", 18, "the run's id, as in every step (schema 2.1 on)"),
            (
                "double",
                "coverage_observable",
                19,
                "observed over observable free cells at the end (explorer.observable); NaN: "
                "not computed (interrupted); schema 2.2 on",
            ),
        ),
    ),
    (
        "Snapshot",
        "The rollout's state at the start of a decision beside its step record (topic "
        "/explog/snapshot, optional: explog branch restores it instead of re-simulating).",
        (
            ("int64", "step", 1, "decision step"),
            ("int64", "ticks", 2, "scan periods simulated"),
            ("double", "path_length_m", 3, ""),
            ("double", "yaw_rad", 4, "the body's yaw"),
            (
                "Array",
                "motion",
                5,
                "(N, 4) float64 vx, vy, omega, dt of the physics' advance "
                "calls since the previous snapshot",
            ),
            ("string", "rng_states", 6, "JSON: numpy bit generator state by stream name"),
            ("uint64", "dropout_seed", 7, ""),
            ("Array", "attempt_cells", 8, "(M,) int64 flat indices of cells with attempts"),
            ("Array", "attempt_counts", 9, "(M,) int16 unsuccessful attempts there"),
            ("Array", "end_game_time_s", 10, "(3,) float64 first time at 90/95/99%, NaN: not yet"),
            ("Array", "end_game_path_m", 11, "(3,) float64 path length then"),
            ("int64", "decisions_after_99", 12, ""),
            ("bytes", "run_id", 13, "the run's id, as in every step"),
        ),
    ),
)


def file_descriptor_proto() -> descriptor_pb2.FileDescriptorProto:
    """The schema as a FileDescriptorProto (what the MCAP schema records carry)."""
    fdp = descriptor_pb2.FileDescriptorProto(name=FILE_NAME, package=PACKAGE, syntax="proto3")
    for name, _comment, fields in MESSAGES:
        message = fdp.message_type.add(name=name)
        for type_, field_name, number, _field_comment in fields:
            repeated = type_.startswith("repeated ")
            base = type_.removeprefix("repeated ")
            field = message.field.add(name=field_name, number=number, json_name=field_name)
            field.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
            if base in _SCALARS:
                field.type = _SCALARS[base]  # type: ignore[assignment]
            else:
                field.type = _F.TYPE_MESSAGE
                field.type_name = f".{PACKAGE}.{base}"
    return fdp


def file_descriptor_set_bytes() -> bytes:
    """Serialized FileDescriptorSet holding the whole file (the schema data of every channel)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(file_descriptor_proto())
    return fds.SerializeToString(deterministic=True)


def proto_source() -> str:
    """The schema as ``.proto`` text (the content of ``explog.proto``)."""
    lines = [
        "// explog record schema. Generated by `python -m recorder.schema`; do not edit.",
        'syntax = "proto3";',
        "",
        f"package {PACKAGE};",
    ]
    for name, comment, fields in MESSAGES:
        lines.append("")
        if comment:
            lines.append(f"// {comment}")
        lines.append(f"message {name} {{")
        for type_, field_name, number, field_comment in fields:
            tail = f"  // {field_comment}" if field_comment else ""
            lines.append(f"  {type_} {field_name} = {number};{tail}")
        lines.append("}")
    return "\n".join(lines) + "\n"


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(file_descriptor_proto())


def message_class(name: str) -> Any:
    """Message class ``explog.NAME`` from the private pool."""
    return message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"{PACKAGE}.{name}"))


Array = message_class("Array")
Pose2D = message_class("Pose2D")
MetricValues = message_class("MetricValues")
Goal = message_class("Goal")
Step = message_class("Step")
Scan = message_class("Scan")
Prediction = message_class("Prediction")
TimingEntry = message_class("TimingEntry")
Timing = message_class("Timing")
Status = message_class("Status")
Snapshot = message_class("Snapshot")
