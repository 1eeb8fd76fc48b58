"""The rollout: the one place where the environment and the planner meet.

``rollout(config)`` yields RunStart, then ScanRecord (every scan) and StepRecord (every
decision) in simulated-time order, then RunSummary. Consumers (recorder sinks, dataset
builders, analysis of a live run) iterate; the rollout knows nothing about them.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from explorer import registry
from explorer.config import RunConfig
from explorer.env import ExplorationEnv, PathFollower
from explorer.metrics.prediction_map import decision_layers
from explorer.planning.decision import Decision, decide
from explorer.planning.frontiers import detect_frontiers
from explorer.planning.paths import inflate, polyline_cells
from explorer.records import (
    FrontierSet,
    PredictionSet,
    Record,
    RunStart,
    RunStatus,
    RunSummary,
    ScanRecord,
    StepRecord,
    StepTimings,
)
from explorer.world.floorplan import Plan, load_plan

_CAP_SLACK_S = 1e-9
"""Simulated time is a sum of scan periods: within this of the cap counts as at the cap."""


class MapPredictor(Protocol):
    """What the PI_* metrics need from the prediction model (explorer.prediction.Predictor)."""

    def predict(
        self,
        log_odds: np.ndarray,
        observed: np.ndarray,
        centroids_ij: np.ndarray,
        *,
        seed: int,
        step: int,
        n_samples: int = 10,
    ) -> PredictionSet: ...


def metrics_for(config: RunConfig, *, with_prediction: bool) -> tuple[str, ...]:
    """Metric names every step computes: the run's own, or (score_all) every registered
    metric it can compute, in registry order."""
    if not config.score_all:
        return (config.method,)
    return tuple(
        m for m in registry.names() if with_prediction or not registry.get(m).needs_prediction
    )


def at_time_cap(env: ExplorationEnv) -> bool:
    """Whether the run's simulated time has reached ``planner.time_cap_s``."""
    return env.sim_time_s >= env.config.planner.time_cap_s - _CAP_SLACK_S


def rollout(
    config: RunConfig,
    *,
    plan: Plan | None = None,
    predictor: MapPredictor | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Iterator[Record]:
    """Explore until nothing is left, the time cap, or ``should_stop()`` returns True."""
    wall0 = time.perf_counter()
    stop = should_stop if should_stop is not None else lambda: False
    plan = plan if plan is not None else load_plan(config.env_path)
    env = ExplorationEnv(config, plan)
    metrics = metrics_for(config, with_prediction=predictor is not None)
    if registry.get(config.method).needs_prediction and predictor is None:
        raise ValueError(f"method {config.method} needs a predictor")
    yield RunStart.of(
        config.to_dict(), plan_json=plan.source_text, geometry=env.geometry, metrics=metrics
    )
    status = RunStatus.FINISHED
    step = 0
    # Start: the footprint is already free; one full turn in place, scanning.
    env.scan()
    yield _scan_record(env, step)
    turn_ticks = math.ceil(
        2 * math.pi / config.robot.angular_speed_radps / config.sensor.scan_period_s
    )
    spin = 2 * math.pi / turn_ticks
    for _ in range(turn_ticks):
        if stop():
            break
        env.tick(None, spin_rad=spin)
        yield _scan_record(env, step)
    while True:
        if stop():
            status = RunStatus.INTERRUPTED
            break
        if at_time_cap(env):
            status = RunStatus.CAPPED
            break
        planned = _decide(env, config, metrics, predictor, step)
        yield _step_record(env, step, planned)
        frontiers, decision = planned.frontiers, planned.decision
        goal = decision.goal
        if goal is None:
            break
        follower = PathFollower(
            decision.waypoints_xy_m,
            goal.pose.yaw_rad,
            speed_mps=config.robot.linear_speed_mps,
            turn_radps=config.robot.angular_speed_radps,
            tolerance_m=config.planner.goal_tolerance_m,
        )
        goal_cells = frontiers.cells_of(goal.frontier_index)
        watch = PathWatch(env, decision.waypoints_xy_m)
        progress: deque[tuple[float, float]] = deque(maxlen=_stuck_window(config) + 1)
        while True:
            env.tick(follower)
            yield _scan_record(env, step)
            if follower.done:
                if not env.map.observed[goal_cells[:, 0], goal_cells[:, 1]].any():
                    # Reached without seeing any cell of the goal frontier (the metric's best
                    # yaw looked elsewhere): turn to face the frontier, scanning.
                    yield from _look_at(
                        env, follower, frontiers.centroids_ij[goal.frontier_index], step
                    )
                # Still nothing seen: a failed attempt. Frontiers that fail
                # max_goal_attempts times are given up, else they trap the robot until the cap.
                if not env.map.observed[goal_cells[:, 0], goal_cells[:, 1]].any():
                    env.attempts[goal_cells[:, 0], goal_cells[:, 1]] += 1
                break
            if at_time_cap(env) or stop():
                break
            if env.map.observed[goal_cells[:, 0], goal_cells[:, 1]].all():
                break
            if watch.blocked(env):
                break
            progress.append((env.pose.x_m, env.pose.y_m))
            if _stuck(progress):
                break
        step += 1
    yield RunSummary(
        status=status,
        exploration_time_s=env.sim_time_s,
        coverage=float(env.coverage),
        decision_steps=step + (1 if status is RunStatus.FINISHED else 0),
        path_length_m=env.path_length_m,
        wall_time_s=time.perf_counter() - wall0,
    )


@dataclass(frozen=True)
class Planned:
    """One decision step's result: what the planner saw and chose, and how long it took."""

    frontiers: FrontierSet
    decision: Decision
    prediction: PredictionSet | None
    timings_s: StepTimings


def _decide(
    env: ExplorationEnv,
    config: RunConfig,
    metrics: Sequence[str],
    predictor: MapPredictor | None,
    step: int,
) -> Planned:
    t_step = t0 = time.perf_counter()
    excluded = env.attempts >= config.planner.max_goal_attempts
    pose = env.pose
    frontiers = detect_frontiers(
        env.map.free,
        env.map.unknown,
        env.geometry.world_to_cell(pose.x_m, pose.y_m),
        min_cells=config.planner.min_frontier_cells,
        excluded=excluded,
    )
    frontiers_s = time.perf_counter() - t0
    prediction = None
    network_s = None
    if predictor is not None and any(registry.get(m).needs_prediction for m in metrics):
        t0 = time.perf_counter()
        prediction = predictor.predict(
            env.map.log_odds,
            env.map.observed,
            frontiers.centroids_ij,
            seed=env.dropout_seed,
            step=step,
            n_samples=config.prediction.n_samples,
        )
        network_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    layers = decision_layers(env.map.log_odds, env.map.observed, prediction)
    layers_s = time.perf_counter() - t0
    decision = decide(
        layers, frontiers, pose, env.geometry, config, metrics=metrics, rng=env.viewpoint_rng
    )
    d = decision.timings_s
    timings = StepTimings(
        frontiers_s=frontiers_s,
        network_s=network_s,
        layers_s=layers_s,
        planning_field_s=d.planning_field_s,
        viewpoints_s=d.viewpoints_s,
        metrics_s=d.metrics_s,
        planning_path_s=d.planning_path_s,
        step_s=time.perf_counter() - t_step,
    )
    return Planned(frontiers, decision, prediction, timings)


def _look_at(
    env: ExplorationEnv, follower: PathFollower, centroid_ij: np.ndarray, step: int
) -> Iterator[ScanRecord]:
    x, y = env.geometry.cell_center_m(centroid_ij[0], centroid_ij[1])
    pose = env.pose
    follower.goal_yaw_rad = math.atan2(y - pose.y_m, x - pose.x_m)
    while not follower.done and not at_time_cap(env):
        env.tick(follower)
        yield _scan_record(env, step)


class PathWatch:
    """Detects a path that became blocked: an obstacle seen after planning on its cells.

    Only obstacles that appear after planning count (the planner already avoided the
    others), and only farther than the robot radius + one cell from the robot, so that the
    robot's own surroundings never trigger an endless replanning loop.
    """

    def __init__(self, env: ExplorationEnv, waypoints_xy_m: np.ndarray) -> None:
        g = env.geometry
        uv = g.world_to_uv_array(waypoints_xy_m)
        self.cells = polyline_cells(uv, g.shape)
        self.radius_cells = g.cells(env.config.robot.radius_m)
        # Only obstacles within the radius of a path cell matter: inflate just the path's
        # bounding box, padded by the radius, instead of the whole map at every tick.
        pad = int(math.ceil(self.radius_cells)) + 1
        lo = self.cells.min(axis=0) - pad if len(self.cells) else np.zeros(2, np.int64)
        hi = self.cells.max(axis=0) + pad + 1 if len(self.cells) else np.zeros(2, np.int64)
        lo = np.maximum(lo, 0)
        self.window = (slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1])))
        self.local = self.cells - lo
        self.before = self._blocked(env)

    def _blocked(self, env: ExplorationEnv) -> np.ndarray:
        m = env.map
        occupied = m.observed[self.window] & (m.log_odds[self.window] > 0)
        inflated = inflate(occupied, self.radius_cells)
        return inflated[self.local[:, 0], self.local[:, 1]]

    def blocked(self, env: ExplorationEnv) -> bool:
        new = self._blocked(env) & ~self.before
        if not new.any():
            return False
        g = env.geometry
        u, v = g.world_to_cell_uv(env.pose.x_m, env.pose.y_m)
        d = np.hypot(self.cells[new, 1] + 0.5 - u, self.cells[new, 0] + 0.5 - v)
        return bool((d > self.radius_cells + 1.0).any())


def _stuck_window(config: RunConfig, window_s: float = 3.0) -> int:
    """Ticks over which a robot with a path left must move at least 5 cm."""
    return int(round(window_s / config.sensor.scan_period_s))


def _stuck(progress: deque[tuple[float, float]]) -> bool:
    """No more than 5 cm of movement over the last few seconds while a path is left."""
    if len(progress) < (progress.maxlen or 0):
        return False
    (x0, y0), (x1, y1) = progress[0], progress[-1]
    return math.hypot(x1 - x0, y1 - y0) < 0.05


def _scan_record(env: ExplorationEnv, step: int) -> ScanRecord:
    return ScanRecord(sim_time_s=env.sim_time_s, step=step, pose=env.pose, coverage=env.coverage)


def _step_record(env: ExplorationEnv, step: int, planned: Planned) -> StepRecord:
    decision = planned.decision
    return StepRecord(
        step=step,
        sim_time_s=env.sim_time_s,
        coverage=env.coverage,
        pose=env.pose,
        log_odds=env.map.log_odds.copy(),
        observed=env.map.observed.copy(),
        frontiers=planned.frontiers,
        viewpoints=decision.viewpoints,
        goal=decision.goal,
        path_xy_m=decision.waypoints_xy_m,
        prediction=planned.prediction,
        timings_s=planned.timings_s,
        scan_ranges_m=_scan_ranges(env),
    )


def _scan_ranges(env: ExplorationEnv) -> np.ndarray | None:
    scan = env.last_scan
    if scan is None:
        return None
    return np.where(scan.hits, scan.ranges_m, np.nan).astype(np.float64)
