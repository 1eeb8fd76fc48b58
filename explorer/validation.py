"""Values and bounds of a run configuration, checked before anything is allocated or written.

The component dataclasses of :mod:`explorer.config` check what each field means (positive,
a probability, a choice); this module checks what every run needs on top, in one place:

- every float is finite (NaN and inf are refused: NaN is not JSON, so a log could not even
  record such a configuration, and inf sizes never end);
- every size has a documented upper bound (:data:`BOUNDS`): the work of a decision step and
  the memory of its arrays grow with them, and a value far beyond any sensible setting would
  hang the run or exhaust memory before failing;
- an estimate of the memory one decision step needs (:func:`estimate_step_bytes`) stays below
  :data:`MAX_STEP_BYTES`.

:func:`validate_config` is called once, at the end of ``RunConfig.__post_init__``, so that
every way of building a configuration (flags, ``--config``, ``--from``, ``--grid``, a log's
configuration) is checked the same way and before any file is created.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

from explorer.errors import InputError

if TYPE_CHECKING:
    from explorer.config import RunConfig

BOUNDS: dict[str, tuple[float, str]] = {
    "seed": (2**63 - 1, "seeds are 64-bit"),
    "robot.radius_m": (10.0, ""),
    "robot.linear_speed_mps": (100.0, ""),
    "robot.angular_speed_radps": (100.0, ""),
    "robot.physics_substeps": (1000, "pymunk steps per command"),
    "robot.collision_slop_m": (1.0, ""),
    "robot.start_clearance_m": (10.0, ""),
    "sensor.n_beams": (3600, "beams per scan: 0.1 degree apart over a full turn"),
    "sensor.scan_period_s": (60.0, "a log's times are int64 nanoseconds; a scan a minute"),
    "sensor.range_noise_std_m": (10.0, ""),
    "mapping.margin_m": (100.0, "the grid grows with it"),
    "planner.min_frontier_cells": (1_000_000, ""),
    "planner.viewpoints_per_frontier": (1000, "candidates scored per frontier and batch"),
    "planner.viewpoint_max_batches": (100, ""),
    "planner.viewpoint_min_radius_m": (100.0, ""),
    "planner.viewpoint_max_radius_m": (100.0, ""),
    "planner.n_yaws": (72, "yaw indices are int8 and every yaw is a full fan of beams"),
    "planner.distance_weight_per_m": (1000.0, ""),
    "planner.fsmi_half_window": (100, "cells on each side of a beam's end"),
    "planner.time_cap_s": (1_000_000.0, "about 11.5 days of simulated time"),
    "planner.goal_tolerance_m": (10.0, ""),
    "planner.max_goal_attempts": (1000, ""),
    "planner.sight_targets": (4096, ""),
    "planner.stuck_window_s": (10_000.0, ""),
    "planner.stuck_distance_m": (10.0, ""),
    "planner.blocked_margin_cells": (1000.0, ""),
    "planner.wide_viewpoints_per_frontier": (4000, ""),
    "planner.wide_max_batches": (100, ""),
    "planner.wide_max_radius_m": (100.0, ""),
    "planner.wide_sight_targets": (4096, ""),
    "planner.relaxed_clearance_m": (10.0, ""),
    "planner.relaxed_cost_factor": (1_000_000.0, ""),
    "planner.stop_frontier_m": (1_000_000.0, "metres of frontier"),
    "planner.replan_period_s": (1_000_000.0, "the longest time cap"),
    "prediction.n_samples": (1000, "MC-dropout passes per frontier"),
}
"""Largest accepted value of each bounded field (dotted name) and why it is bounded."""

LOWER_BOUNDS: dict[str, tuple[float, str]] = {
    "sensor.scan_period_s": (1e-3, "scans per simulated second grow as its inverse"),
    "mapping.resolution_m": (1e-3, "the grid grows as its inverse squared"),
    "sensor.fov_rad": (1e-3, "beams fov / n_beams apart: far narrower, they coincide"),
    "robot.angular_speed_radps": (1e-3, "the first full turn takes 2*pi / speed of scans"),
    "robot.linear_speed_mps": (1e-4, "a goal's pursuit takes distance / speed of scans"),
}
"""Smallest accepted value of fields whose work grows as they shrink."""

COUNT_BOUNDS: dict[str, tuple[int, str]] = {
    "--replicates": (1000, "each is a whole branched run"),
    "--workers": (256, "each is a process holding a run"),
    "--n-samples": (1000, "MC-dropout passes per frontier, as prediction.n_samples"),
    "--runs-per-plan": (100_000, "each is a whole run"),
}
"""Largest accepted value of each count-like command-line option and why."""

MAX_SCANS = 100_000_000
"""At most this many scans per run (planner.time_cap_s / sensor.scan_period_s)."""
MAX_STEP_BYTES = 4 << 30
"""Refuse a configuration whose decision step is estimated to need more memory than this."""


def _leaves(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            out.extend(_leaves(value, f"{prefix}{f.name}."))
        else:
            out.append((prefix + f.name, value))
    return out


def estimate_step_bytes(config: RunConfig) -> int:
    """Rough upper estimate of the memory one decision step allocates for its candidates.

    Per frontier and batch the planner scores every candidate at every yaw: a table of
    ``viewpoints x n_yaws`` values per metric, and a fan of ``n_beams x n_yaws`` beams of up
    to ``max_range / resolution`` cells traced per candidate (8 bytes a cell index, a few
    features a cell).
    """
    p, s, m = config.planner, config.sensor, config.mapping
    candidates = max(
        p.viewpoints_per_frontier * p.viewpoint_max_batches,
        p.wide_viewpoints_per_frontier * p.wide_max_batches,
    )
    cells_per_beam = math.ceil(s.max_range_m / m.resolution_m) + 1
    fan = s.n_beams * p.n_yaws * cells_per_beam * 8 * 4
    tables = candidates * p.n_yaws * 8 * 8
    return int(fan + tables)


def check_count(option: str, value: int, *, low: int = 0) -> int:
    """``value`` of a count-like option (:data:`COUNT_BOUNDS`), or one InputError line."""
    high, why = COUNT_BOUNDS[option]
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise InputError(f"{option} must be an integer from {low} to {high} ({why}), got {value!r}")
    return value


def validate_config(config: RunConfig) -> None:
    """Refuse (one InputError line naming the field) a non-finite number, a value beyond its
    bound, or a configuration whose step would need more than :data:`MAX_STEP_BYTES`."""
    for name, value in _leaves(config):
        if isinstance(value, bool):
            continue
        if isinstance(value, float) and not math.isfinite(value):
            raise InputError(f"{name} must be a finite number, got {value!r}")
        if isinstance(value, int | float):
            if name in BOUNDS:
                high, why = BOUNDS[name]
                if value > high:
                    because = f" ({why})" if why else ""
                    raise InputError(f"{name} must be at most {high:g}{because}, got {value!r}")
            if name in LOWER_BOUNDS:
                low, why = LOWER_BOUNDS[name]
                if value < low:
                    raise InputError(f"{name} must be at least {low:g} ({why}), got {value!r}")
    scans = config.planner.time_cap_s / config.sensor.scan_period_s
    if scans > MAX_SCANS:
        raise InputError(
            f"planner.time_cap_s / sensor.scan_period_s is {scans:.3g} scans, at most "
            f"{MAX_SCANS:.0e}; use a shorter time cap or a longer scan period"
        )
    need = estimate_step_bytes(config)
    if need > MAX_STEP_BYTES:
        raise InputError(
            f"a decision step would need about {need / 2**30:.1f} GiB (viewpoints x batches x "
            f"n_yaws x n_beams x range cells), at most {MAX_STEP_BYTES / 2**30:.0f} GiB; use "
            "fewer viewpoints, yaws or beams, or a coarser mapping.resolution_m"
        )
