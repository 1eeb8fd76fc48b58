"""Goal monitors: the rules that end the pursuit of a goal (docs/method.md section 4.5).

While the robot drives towards a goal, the rollout asks each monitor of the pursuit, after
every tick and in a fixed order, whether the goal has ended; the first that answers with a
:class:`explorer.records.GoalEnd` ends it, and the next decision step logs that value:

1. :class:`Arrived` -- at the viewpoint: ``reached``, or ``unseen`` / ``given_up`` when no cell
   of the goal frontier was seen even after turning to face it;
2. :class:`RunOver` -- the time cap or a stop request (not a goal end: the run ends);
3. :class:`Cleared` -- every cell of the goal frontier observed;
4. the replanning policy's monitors (:mod:`explorer.replanning`), e.g. ``shrunk``;
5. :class:`Blocked` -- an obstacle seen after planning blocks the path;
6. :class:`Stuck` -- the robot did not move for ``planner.stuck_window_s``.

A monitor is one small object with ``check(pursuit) -> GoalEnd | None``; one that holds state
(the path's cells, the recent positions) is made afresh for each goal.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from explorer.config import RunConfig
from explorer.env import ExplorationEnv, PathFollower
from explorer.planning.paths import inflate, polyline_cells
from explorer.records import GoalEnd, ScanRecord

if TYPE_CHECKING:
    from explorer.rollout import Planned

_CAP_SLACK_S = 1e-9
"""Simulated time is a sum of scan periods: within this of the cap counts as at the cap."""


def at_time_cap(env: ExplorationEnv) -> bool:
    """Whether the run's simulated time has reached ``planner.time_cap_s``."""
    return env.sim_time_s >= env.config.planner.time_cap_s - _CAP_SLACK_S


@dataclass
class Pursuit:
    """One goal being driven to: what the monitors look at.

    ``emit`` passes on a scan a monitor makes (the arrival's turn towards the frontier);
    ``redecide`` makes a fresh decision now (for a policy that re-decides while driving);
    a monitor that ends the goal with a decision already made leaves it in ``replacement``,
    and the rollout logs it as the next step instead of deciding again.
    """

    env: ExplorationEnv
    config: RunConfig
    planned: Planned
    follower: PathFollower
    goal_cells: np.ndarray  # (N, 2) int64 cells of the goal frontier
    step: int
    emit: Callable[[ScanRecord], None]
    redecide: Callable[[], Planned]
    should_stop: Callable[[], bool]
    started_s: float  # simulated time of the decision
    replacement: Planned | None = None

    def goal_observed(self) -> np.ndarray:
        """(N,) bool: which cells of the goal frontier are observed now."""
        return self.env.map.observed[self.goal_cells[:, 0], self.goal_cells[:, 1]]


class GoalMonitor(Protocol):
    """One goal-ending rule."""

    def check(self, pursuit: Pursuit) -> GoalEnd | None: ...


def count_attempt(env: ExplorationEnv, config: RunConfig, cells: np.ndarray) -> GoalEnd:
    """One more unsuccessful attempt on these frontier cells; GIVEN_UP once they drop out."""
    env.attempts[cells[:, 0], cells[:, 1]] += 1
    if (env.attempts[cells[:, 0], cells[:, 1]] >= config.planner.max_goal_attempts).any():
        return GoalEnd.GIVEN_UP
    return GoalEnd.UNSEEN


class Arrived:
    """At the viewpoint (position and yaw): ``reached`` if any cell of the goal frontier is
    observed; else turn to face its centroid, scanning, and if still none is, one failed
    attempt (``unseen``, or ``given_up`` when its cells reach planner.max_goal_attempts)."""

    def check(self, p: Pursuit) -> GoalEnd | None:
        if not p.follower.done:
            return None
        if not p.goal_observed().any():
            # The metric's best yaw looked elsewhere: turn to face the frontier, scanning.
            goal = p.planned.decision.goal
            assert goal is not None
            centroid = p.planned.frontiers.centroids_ij[goal.frontier_index]
            for record in _look_at(p.env, p.follower, centroid, p.step):
                p.emit(record)
        if not p.goal_observed().any():
            # Frontiers that fail max_goal_attempts times are given up, else they trap the
            # robot until the cap.
            return count_attempt(p.env, p.config, p.goal_cells)
        return GoalEnd.REACHED


class RunOver:
    """The time cap or a stop request: the pursuit ends with the run (never logged)."""

    def check(self, p: Pursuit) -> GoalEnd | None:
        return GoalEnd.NONE if at_time_cap(p.env) or p.should_stop() else None


class Cleared:
    """Every cell of the goal frontier has been observed on the way."""

    def check(self, p: Pursuit) -> GoalEnd | None:
        return GoalEnd.CLEARED if p.goal_observed().all() else None


class Blocked:
    """An obstacle seen after planning blocks the path (see :class:`PathWatch`)."""

    def __init__(self, p: Pursuit) -> None:
        self.watch = PathWatch(p.env, p.planned.decision.waypoints_xy_m)

    def check(self, p: Pursuit) -> GoalEnd | None:
        return GoalEnd.BLOCKED if self.watch.blocked(p.env) else None


class Stuck:
    """Less than planner.stuck_distance_m of movement over planner.stuck_window_s with path
    left; on a relaxed-clearance path this also counts one failed attempt, so that a path the
    body cannot drive is not retried forever."""

    def __init__(self, p: Pursuit) -> None:
        ticks = int(round(p.config.planner.stuck_window_s / p.config.sensor.scan_period_s))
        self.progress: deque[tuple[float, float]] = deque(maxlen=ticks + 1)

    def check(self, p: Pursuit) -> GoalEnd | None:
        self.progress.append((p.env.pose.x_m, p.env.pose.y_m))
        if len(self.progress) < (self.progress.maxlen or 0):
            return None
        (x0, y0), (x1, y1) = self.progress[0], self.progress[-1]
        if math.hypot(x1 - x0, y1 - y0) >= p.config.planner.stuck_distance_m:
            return None
        if p.planned.decision.relaxed:
            count_attempt(p.env, p.config, p.goal_cells)
        return GoalEnd.STUCK


def _look_at(
    env: ExplorationEnv, follower: PathFollower, centroid_ij: np.ndarray, step: int
) -> Iterator[ScanRecord]:
    x, y = env.geometry.cell_center_m(centroid_ij[0], centroid_ij[1])
    pose = env.pose
    follower.goal_yaw_rad = math.atan2(y - pose.y_m, x - pose.x_m)
    while not follower.done and not at_time_cap(env):
        env.tick(follower)
        yield scan_record(env, step)


def scan_record(env: ExplorationEnv, step: int) -> ScanRecord:
    ranges = scan_ranges(env) if env.config.sensor.log_all_scans else None
    return ScanRecord(
        sim_time_s=env.sim_time_s, step=step, pose=env.pose, coverage=env.coverage, ranges_m=ranges
    )


def scan_ranges(env: ExplorationEnv) -> np.ndarray | None:
    """(B,) float64 ranges of the latest scan, NaN where nothing was hit; None before one."""
    scan = env.last_scan
    if scan is None:
        return None
    return np.where(scan.hits, scan.ranges_m, np.nan).astype(np.float64)


class PathWatch:
    """Detects a path that became blocked: an obstacle seen after planning on its cells.

    Only obstacles that appear after planning count (the planner already avoided the
    others), and only farther than the robot radius + planner.blocked_margin_cells from the
    robot, so that the robot's own surroundings never trigger an endless replanning loop.
    """

    def __init__(self, env: ExplorationEnv, waypoints_xy_m: np.ndarray) -> None:
        g = env.geometry
        uv = g.world_to_uv_array(waypoints_xy_m)
        self.cells = polyline_cells(uv, g.shape)
        self.radius_cells = g.cells(env.config.robot.radius_m)
        self.margin_cells = env.config.planner.blocked_margin_cells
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
        return bool((d > self.radius_cells + self.margin_cells).any())
