"""Record types that explorer yields and recorder writes: the contract between the two.

A run yields, in order: one :class:`RunStart`, then :class:`ScanRecord` (every scan, 10 Hz of
simulated time) and :class:`StepRecord` (every decision step) interleaved in simulated-time
order, then one :class:`RunSummary`. Arrays are numpy; shapes and dtypes are fixed below and
recorder stores them losslessly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from enum import StrEnum
from pathlib import PurePath
from typing import Any

import numpy as np

from explorer import registry
from explorer.mapping.grid import GridGeometry

RECORD_SCHEMA_VERSION = "2.2"
"""major.minor of the record layout; a reader refuses an unknown major version.

1.1: compact prediction messages, Foxglove-ready channels; 1.2: scan beams in the step record.
2.0: the run's description (configuration, plan, inputs' sha256) and provenance moved from an
unchecked MCAP metadata record into CRC-covered attachments. 2.1: a ``/scan``
foxglove.LaserScan channel (the decision steps' beams); the prediction display grids on a
log variance scale, predicted cells coloured; every step and status message carries the run
id (configuration and plan sha256) that the reader checks against the run description and
provenance; ``redecided`` among the goal ends (the periodic replanning policy). 2.2: the
status carries ``coverage_observable``; a ``/prediction/areas`` foxglove.SceneUpdate channel
(each frontier's predicted area outlined); with ``sensor.log_all_scans`` every scan's ranges
(``/explog/scan`` and ``/scan``). Older 2.x logs read the same records."""


@dataclass(frozen=True)
class Pose2D:
    """Robot pose in the world frame."""

    x_m: float
    y_m: float
    yaw_rad: float


@dataclass(frozen=True)
class FrontierSet:
    """All frontiers of one decision step, concatenated.

    Frontier f owns ``cells_ij[offsets[f]:offsets[f+1]]``.
    """

    cells_ij: np.ndarray  # (N, 2) int32, (row, col) of every frontier cell
    offsets: np.ndarray  # (F + 1,) int64, offsets[0] = 0, offsets[-1] = N
    centroids_ij: np.ndarray  # (F, 2) float64, mean (row, col) of each frontier's cells

    @property
    def count(self) -> int:
        return int(self.centroids_ij.shape[0])

    def cells_of(self, f: int) -> np.ndarray:
        return self.cells_ij[self.offsets[f] : self.offsets[f + 1]]

    @staticmethod
    def empty() -> FrontierSet:
        return FrontierSet(
            cells_ij=np.zeros((0, 2), np.int32),
            offsets=np.zeros(1, np.int64),
            centroids_ij=np.zeros((0, 2), np.float64),
        )


@dataclass(frozen=True)
class ViewpointSet:
    """Every kept candidate position of one decision step, with its metric values.

    For each metric name m computed in the step, ``values[m][k]`` is the best value over the
    n_yaws yaws at position k and ``yaw_index[m][k]`` the yaw (index into
    ``2*pi*j/n_yaws``) that attains it; the lowest index wins ties.
    """

    xy_m: np.ndarray  # (V, 2) float64 world position
    frontier_index: np.ndarray  # (V,) int32, frontier each position was sampled for
    values: Mapping[str, np.ndarray]  # metric -> (V,) float64
    yaw_index: Mapping[str, np.ndarray]  # metric -> (V,) int8

    @property
    def count(self) -> int:
        return int(self.xy_m.shape[0])

    @staticmethod
    def empty() -> ViewpointSet:
        return ViewpointSet(
            xy_m=np.zeros((0, 2), np.float64),
            frontier_index=np.zeros(0, np.int32),
            values={},
            yaw_index={},
        )


@dataclass(frozen=True)
class Goal:
    """The chosen viewpoint V_i of the goal frontier."""

    frontier_index: int
    viewpoint_index: int  # index into the step's ViewpointSet
    pose: Pose2D
    information: float  # I(V_i) under the run's method
    path_cost_m: float  # shortest-path length from the robot to V_i
    utility: float  # I * exp(-lambda * cost)


@dataclass(frozen=True)
class PredictionSet:
    """Network prediction at each frontier: the central area's mean and MC variance."""

    offsets_ij: np.ndarray  # (F, 2) int32, map (row, col) of each patch's [0, 0] cell
    mean: np.ndarray  # (F, A, A) float32, occupancy probability
    variance: np.ndarray  # (F, A, A) float32, MC-dropout variance

    @staticmethod
    def empty(area: int = 80) -> PredictionSet:
        return PredictionSet(
            offsets_ij=np.zeros((0, 2), np.int32),
            mean=np.zeros((0, area, area), np.float32),
            variance=np.zeros((0, area, area), np.float32),
        )

    def on_grid(self, shape: tuple[int, int]) -> MergedPrediction:
        """The patches averaged on an (H, W) map grid (patches sticking out are clipped).

        The one patch-averaging function: the prediction map of the PI_* metrics
        (:mod:`explorer.metrics.prediction_map`) and the viewers' display both use it.
        """
        h, w = shape
        total = np.zeros((h, w), np.float64)
        total_var = np.zeros((h, w), np.float64)
        count = np.zeros((h, w), np.int32)
        for (i0, j0), mean, var in zip(self.offsets_ij, self.mean, self.variance, strict=True):
            a_i, a_j = mean.shape
            r0, r1 = max(int(i0), 0), min(int(i0) + a_i, h)
            c0, c1 = max(int(j0), 0), min(int(j0) + a_j, w)
            if r0 >= r1 or c0 >= c1:
                continue
            src = (slice(r0 - int(i0), r1 - int(i0)), slice(c0 - int(j0), c1 - int(j0)))
            total[r0:r1, c0:c1] += mean[src]
            total_var[r0:r1, c0:c1] += var[src]
            count[r0:r1, c0:c1] += 1
        n = np.maximum(count, 1)
        return MergedPrediction(mean=total / n, variance=total_var / n, count=count)


@dataclass(frozen=True, eq=False)
class MergedPrediction:
    """A :class:`PredictionSet` on the map grid: each cell's mean over the patches covering it."""

    mean: np.ndarray  # (H, W) float64 occupancy probability, 0 where no patch covers the cell
    variance: np.ndarray  # (H, W) float64 MC variance, 0 where no patch covers the cell
    count: np.ndarray  # (H, W) int32, patches covering the cell


@dataclass(frozen=True)
class StepTimings:
    """Wall-clock seconds of one decision step's parts (not covered by determinism).

    Logged on the timing channel as one entry per field, in field order; ``network_s`` is
    None (and not logged) when the step ran no prediction.
    """

    frontiers_s: float = 0.0
    """Frontier detection."""
    network_s: float | None = None
    """Map prediction (MC-dropout passes) at every frontier."""
    layers_s: float = 0.0
    """The map layers (and prediction map) the metrics read."""
    planning_field_s: float = 0.0
    """Passable map and distance field from the robot."""
    viewpoints_s: float = 0.0
    """Viewpoint sampling."""
    metrics_s: float = 0.0
    """Scoring every viewpoint with every metric of the run."""
    planning_path_s: float = 0.0
    """Goal choice, A* and path shortcutting."""
    step_s: float = 0.0
    """The whole decision step."""

    def items(self) -> list[tuple[str, float]]:
        """(name, seconds) of every measured part, in field order."""
        out = []
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out.append((f.name, float(value)))
        return out

    @staticmethod
    def from_items(items: Mapping[str, float]) -> StepTimings:
        """The inverse of :meth:`items`; ``KeyError`` naming an unknown entry."""
        known = {f.name for f in fields(StepTimings)}
        for name in items:
            if name not in known:
                raise KeyError(f"unknown timing entry {name!r}")
        return StepTimings(**{name: float(v) for name, v in items.items()})


class GoalEnd(StrEnum):
    """Why the robot stopped pursuing the previous step's goal (logged with the next step)."""

    NONE = ""
    """The first step: there was no previous goal."""
    REACHED = "reached"
    """Arrived at the viewpoint and saw part of the frontier."""
    CLEARED = "cleared"
    """Every cell of the goal frontier was observed on the way."""
    UNSEEN = "unseen"
    """Arrived, but no cell of the frontier was observed (an unsuccessful attempt)."""
    GIVEN_UP = "given_up"
    """Arrived unseen for the planner.max_goal_attempts-th time: its cells stop counting."""
    SHRUNK = "shrunk"
    """Fewer than planner.min_frontier_cells of the goal frontier were left unobserved (only
    with planner.replanning = when_shrunk)."""
    BLOCKED = "blocked"
    """An obstacle seen after planning blocked the path."""
    STUCK = "stuck"
    """The robot did not move for planner.stuck_window_s with path left."""
    REDECIDED = "redecided"
    """A periodic re-decision (planner.replanning = periodic) chose a goal on another
    frontier; the step that logs this is that re-decision."""


@dataclass(frozen=True)
class StateSnapshot:
    """The rollout's state at the start of a decision that its step record does not hold.

    With the step record of the same decision (map, pose, sim time, latest beams, previous
    goal end) it is everything the rollout carries there (:mod:`explorer.snapshot` captures
    and restores it): the physics as the motion commands since the previous snapshot (the
    pymunk space's contact cache and broad phase depend on its whole history, so the history
    is replayed, not a body state set), the clock in ticks, the travelled distance, every
    random stream's state, the goal attempt counters (given-up cells are those at
    ``planner.max_goal_attempts``) and the end-game tracker. Goal monitors and the replanning
    policy are made afresh for every goal, so at the start of a decision they hold nothing.
    """

    step: int
    ticks: int  # scan periods simulated so far
    path_length_m: float
    yaw_rad: float  # the body's yaw (integrated by the controller, not pymunk)
    motion: np.ndarray
    """(N, 4) float64 vx_mps, vy_mps, omega_radps, dt_s of every World.advance call since the
    previous snapshot (since the start for the first one)."""
    rng_states: str  # JSON: numpy bit generator state by stream name
    dropout_seed: int  # the dropout masks' seed (a replicate reseeds it)
    attempt_cells: np.ndarray  # (M,) int64 flat indices of the cells with attempts > 0
    attempt_counts: np.ndarray  # (M,) int16 their unsuccessful attempts
    end_game_time_s: np.ndarray  # (3,) float64 first time at 90/95/99% coverage, NaN: not yet
    end_game_path_m: np.ndarray  # (3,) float64 path length then, NaN: not yet
    decisions_after_99: int


@dataclass(frozen=True)
class StepRecord:
    """One decision step: the state the planner saw and what it chose."""

    step: int
    sim_time_s: float
    coverage: float  # fraction of ground-truth free cells observed
    pose: Pose2D
    log_odds: np.ndarray  # (H, W) float32, 0 = unknown prior
    observed: np.ndarray  # (H, W) bool, True once a cell was updated
    frontiers: FrontierSet
    viewpoints: ViewpointSet
    goal: Goal | None  # None on the final step (nothing left to explore)
    path_xy_m: np.ndarray  # (P, 2) float64 waypoints from the robot to the goal
    prediction: PredictionSet | None  # None when the run computes no prediction
    timings_s: StepTimings = field(default_factory=StepTimings)  # wall clock, not determinism
    scan_ranges_m: np.ndarray | None = None
    """(B,) float64 ranges of the latest scan's beams (beam k at yaw - fov/2 + (k + 0.5) fov/B),
    NaN where nothing was hit within the maximum range; None if not recorded. For viewers."""
    previous_goal_end: GoalEnd = GoalEnd.NONE  # why the previous step's goal ended
    relaxed_clearance: bool = False  # the goal was planned with the relaxed clearance
    snapshot: StateSnapshot | None = None
    """The rest of the rollout's state at the start of this decision (for ``explog branch``);
    None where the run took none (``snapshots`` off, a log written before, a decision made
    inside a pursuit)."""


@dataclass(frozen=True)
class ScanRecord:
    """One scan (10 Hz of simulated time): pose and coverage at the sensor's rate."""

    sim_time_s: float
    step: int  # decision step the robot is executing
    pose: Pose2D
    coverage: float
    ranges_m: np.ndarray | None = field(default=None, compare=False)
    """(B,) float64 ranges of this scan's beams, as :attr:`StepRecord.scan_ranges_m`; only
    with ``sensor.log_all_scans`` (None otherwise). Not part of ``==``."""


@dataclass(frozen=True)
class RunStart:
    """Written first: everything needed to interpret and reproduce the run.

    Besides the resolved configuration it carries, typed, every fact a sink needs to draw
    the run (sinks never read ``config``); build it with :meth:`of`, which reads them from
    the configuration in one place.
    """

    config: Mapping[str, Any]  # RunConfig.to_dict()
    plan_json: str  # the floor plan file's text, verbatim
    geometry: GridGeometry  # placement of the map grid
    metrics: tuple[str, ...]  # metric names computed at every step
    method: str  # the metric that chooses the goal
    n_yaws: int  # yaw j of a viewpoint is 2*pi*j/n_yaws
    robot_radius_m: float
    fov_rad: float  # the camera's horizontal field of view
    max_range_m: float  # the camera's range
    display_names: Mapping[str, str]  # metric -> its notation (mathtext), for every metric
    units: Mapping[str, str]  # metric -> unit of its values ("1" for an unregistered one)
    seed: int  # the run seed (viewers name recordings by plan, method and seed)
    plan_name: str  # the plan file's stem, e.g. "env1"
    record_schema_version: str = RECORD_SCHEMA_VERSION
    inputs: Mapping[str, str] = field(default_factory=dict)
    """sha256 (hex) of each input file the run read, e.g. ``plan_sha256``, ``weights_sha256``."""
    provenance: Mapping[str, str] = field(default_factory=dict)
    """Hashes the result depends on (config, package sources, weights) and the git commit;
    filled by the composition root (explog/provenance.py), empty from a bare rollout. Stored
    in the log's CRC-covered provenance attachment, outside the messages, so it never changes
    a message digest; read back as given."""

    @staticmethod
    def of(
        config: Mapping[str, Any],
        *,
        plan_json: str,
        geometry: GridGeometry,
        metrics: tuple[str, ...],
        record_schema_version: str = RECORD_SCHEMA_VERSION,
        provenance: Mapping[str, str] | None = None,
    ) -> RunStart:
        """The RunStart of a resolved configuration (``RunConfig.to_dict()``).

        ``KeyError``/``TypeError``/``ValueError`` when ``config`` lacks one of the facts.
        """
        return RunStart(
            config=config,
            plan_json=plan_json,
            geometry=geometry,
            metrics=tuple(metrics),
            method=str(config["method"]),
            n_yaws=int(config["planner"]["n_yaws"]),
            robot_radius_m=float(config["robot"]["radius_m"]),
            fov_rad=float(config["sensor"]["fov_rad"]),
            max_range_m=float(config["sensor"]["max_range_m"]),
            display_names={m: registry.display_name(m) for m in metrics},
            units={m: registry.get(m).unit if m in registry.names() else "1" for m in metrics},
            record_schema_version=record_schema_version,
            seed=int(config["seed"]),
            plan_name=PurePath(str(config["env_path"])).stem or "run",
            provenance=dict(provenance or {}),
        )


class RunStatus(StrEnum):
    """How a run ended. A ``StrEnum``: it compares equal to, and is logged as, its value."""

    FINISHED = "finished"
    """No frontier is left that the robot could reach."""
    CAPPED = "capped"
    """The simulated-time cap was reached first."""
    STALLED = "stalled"
    """Frontiers remain that the planner could not serve (the summary says why)."""
    INTERRUPTED = "interrupted"
    """Stopped by a signal, or the writer closed without the rollout's summary."""


@dataclass(frozen=True)
class EndGame:
    """How the run spent its last few percent (simulated time; None = never reached)."""

    time_to_90_s: float | None = None
    time_to_95_s: float | None = None
    time_to_99_s: float | None = None
    time_after_95_s: float | None = None  # exploration time minus time_to_95_s
    time_after_99_s: float | None = None
    distance_after_95_m: float | None = None  # path driven after coverage first reached 95%
    distance_after_99_m: float | None = None
    decisions_after_99: int = 0  # goals chosen once coverage had reached 99%


class Termination(StrEnum):
    """Why the run ended (RunSummary.termination); the status follows from it."""

    COMPLETE = "complete"
    """No frontier left: finished."""
    NO_VIEWPOINT = "no_viewpoint"
    """Frontiers left, none with a reachable viewpoint even with relaxed clearance: stalled."""
    GIVEN_UP = "given_up"
    """Only frontiers left that were given up after repeated unsuccessful visits: stalled."""
    TIME_CAP = "time_cap"
    """planner.time_cap_s reached: capped."""
    SIGNAL = "signal"
    """Stopped from outside: interrupted."""
    FRONTIER_SIZE = "frontier_size"
    """The frontiers left total less than planner.stop_frontier_m: finished."""


@dataclass(frozen=True)
class RunSummary:
    """Written last."""

    status: RunStatus
    exploration_time_s: float  # simulated
    coverage: float
    decision_steps: int
    path_length_m: float
    wall_time_s: float
    termination: Termination | None = None  # None when the rollout's own summary never came
    termination_detail: str = ""  # one line, e.g. how many frontiers and cells were left
    frontiers_left: int = 0  # frontiers (of at least min_frontier_cells) at the end
    frontier_cells_left: int = 0
    end_game: EndGame = field(default_factory=EndGame)
    coverage_observable: float | None = None
    """Observed free cells over the observable free cells united with the observed ones
    (:mod:`explorer.observable`), on the final map; None where it was not computed (an
    interrupted run, a log before record schema 2.2)."""


Record = RunStart | ScanRecord | StepRecord | RunSummary
"""Everything a rollout yields and a recorder writes (the order is in the module docstring)."""
