"""State snapshots: capture the rollout's state at the start of a decision, and restore it.

A :class:`explorer.records.StateSnapshot` holds what the decision's :class:`StepRecord` does
not: the step record already carries the map (log-odds and observed, bit for bit), the pose,
the simulated time, the latest beams and the previous goal's end. Restoring builds the
environment as the run did (same configuration and plan: walls, ground truth, start pose),
replays the physics' motion commands of every snapshot up to the decision (the pymunk space's
contact cache, warm-started impulses and broad-phase tree depend on the whole history: a body
position set from outside would not continue bit for bit after a contact), then sets the map,
clock, travelled distance, random streams, goal attempt counters and the end-game tracker.

What is not in a snapshot because it holds nothing at the start of a decision: the goal
monitors and the replanning policy (made afresh for every goal), a pending re-decision (a
decision made inside a pursuit, by the periodic policy, gets no snapshot: see
:func:`takes_snapshots`), the prediction model (its dropout masks are seeded per step).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from explorer.config import RunConfig
from explorer.env import ExplorationEnv
from explorer.mapping.raycast import beam_angles
from explorer.records import GoalEnd, StateSnapshot, StepRecord
from explorer.world.physics import Scan

THRESHOLDS = (0.90, 0.95, 0.99)
"""The end-game tracker's coverage thresholds, in the snapshot's order."""


class SnapshotMismatch(ValueError):
    """A restored state disagrees with the logged step (another pymunk or code version)."""


def takes_snapshots(config: RunConfig) -> bool:
    """Whether a run can snapshot its decisions: not under a policy that re-decides while
    driving (``periodic``), whose decisions inside a pursuit have no state of their own to
    restore; such logs branch by re-simulation."""
    return config.planner.replanning != "periodic"


def _rngs(env: ExplorationEnv) -> dict[str, np.random.Generator]:
    return {
        "viewpoints": env.viewpoint_rng,
        "wide_search": env.wide_rng,
        "sensor_noise": env.world._noise_rng,
    }


def capture(
    env: ExplorationEnv,
    step: int,
    *,
    first: dict[float, tuple[float, float]],
    decisions_after_99: int,
) -> StateSnapshot:
    """The state at the start of decision ``step`` (before it draws from any stream); takes
    the physics' motion since the previous capture."""
    states = {name: rng.bit_generator.state for name, rng in _rngs(env).items()}
    cells = np.flatnonzero(env.attempts).astype(np.int64)
    nan = float("nan")
    return StateSnapshot(
        step=step,
        ticks=env.ticks,
        path_length_m=env.path_length_m,
        yaw_rad=env.world.yaw_rad,
        motion=env.world.take_motion(),
        rng_states=json.dumps(states, sort_keys=True, separators=(",", ":")),
        dropout_seed=int(env.dropout_seed),
        attempt_cells=cells,
        attempt_counts=env.attempts.reshape(-1)[cells].astype(np.int16),
        end_game_time_s=np.array([first.get(t, (nan, nan))[0] for t in THRESHOLDS]),
        end_game_path_m=np.array([first.get(t, (nan, nan))[1] for t in THRESHOLDS]),
        decisions_after_99=decisions_after_99,
    )


@dataclass(frozen=True)
class Restored:
    """What :func:`restore` gives the rollout besides the environment's state."""

    step: int
    previous_end: GoalEnd
    first: dict[float, tuple[float, float]]  # the end-game tracker's thresholds reached
    decisions_after_99: int


def chain(steps: Sequence[StepRecord], at_step: int) -> int | None:
    """The latest decision ``<= at_step`` that can be restored: its snapshot and those of
    every earlier snapshotted decision hold the whole motion history (the first snapshot is
    at step 0). None when the log has none (written without snapshots, or before them)."""
    if not steps or steps[0].snapshot is None:
        return None
    best = None
    for st in steps[: at_step + 1]:
        if st.snapshot is not None:
            best = st.step
    return best


def restore(env: ExplorationEnv, steps: Sequence[StepRecord], at_step: int) -> Restored:
    """Put ``env`` (freshly built from the run's configuration and plan) into the state at the
    start of decision ``at_step``, from the snapshots of ``steps[0..at_step]``; that step must
    have a snapshot. Raises SnapshotMismatch when the replayed physics does not land on the
    logged pose (another pymunk build: branch by re-simulation instead)."""
    record = steps[at_step]
    snap = record.snapshot
    if snap is None:
        raise ValueError(f"decision {at_step} has no snapshot")
    world = env.world
    world.take_motion()
    for st in steps[: at_step + 1]:
        if st.snapshot is not None:
            world.replay(st.snapshot.motion)
    world.motion[:] = [tuple(row) for row in np.asarray(snap.motion).tolist()]
    pose = env.pose
    if (pose.x_m, pose.y_m, world.yaw_rad) != (
        record.pose.x_m,
        record.pose.y_m,
        snap.yaw_rad,
    ) or world.yaw_rad != record.pose.yaw_rad:
        raise SnapshotMismatch(
            f"decision {at_step}: the replayed motion ends at {pose}, the log has {record.pose}"
        )
    env.map.log_odds = np.array(record.log_odds, np.float32, copy=True, order="C")
    env.map.observed = np.array(record.observed, bool, copy=True, order="C")
    env.ticks = snap.ticks
    env.sim_time_s = record.sim_time_s
    env.path_length_m = snap.path_length_m
    for name, state in json.loads(snap.rng_states).items():
        _rngs(env)[name].bit_generator.state = state
    env.dropout_seed = snap.dropout_seed
    env.attempts = np.zeros(env.geometry.shape, np.int16)
    env.attempts.reshape(-1)[np.asarray(snap.attempt_cells, np.int64)] = snap.attempt_counts
    env.last_scan = _last_scan(env, record)
    first = {
        t: (float(snap.end_game_time_s[k]), float(snap.end_game_path_m[k]))
        for k, t in enumerate(THRESHOLDS)
        if not np.isnan(snap.end_game_time_s[k])
    }
    return Restored(at_step, record.previous_goal_end, first, snap.decisions_after_99)


def _last_scan(env: ExplorationEnv, record: StepRecord) -> Scan | None:
    """The decision's latest scan as the step record holds it (its beams, NaN = no return):
    all the rollout reads of it again is that record's beams."""
    if record.scan_ranges_m is None:
        return None
    ranges = np.asarray(record.scan_ranges_m, np.float64)
    hits = ~np.isnan(ranges)
    s = env.config.sensor
    angles = beam_angles(record.pose.yaw_rad, s.fov_rad, s.n_beams)
    full = np.where(hits, ranges, s.max_range_m)
    return Scan(record.pose.x_m, record.pose.y_m, angles, full, hits)
