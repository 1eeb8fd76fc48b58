"""Record types that explorer yields and recorder writes: the contract between the two.

A run yields, in order: one :class:`RunStart`, then :class:`ScanRecord` (every scan, 10 Hz of
simulated time) and :class:`StepRecord` (every decision step) interleaved in simulated-time
order, then one :class:`RunSummary`. Arrays are numpy; shapes and dtypes are fixed below and
recorder stores them losslessly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from explorer.mapping.grid import GridGeometry

RECORD_SCHEMA_VERSION = "1.1"
"""major.minor of the record layout; a reader refuses an unknown major version."""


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
    timings_s: Mapping[str, float] = field(default_factory=dict)  # wall clock, not determinism


@dataclass(frozen=True)
class ScanRecord:
    """One scan (10 Hz of simulated time): pose and coverage at the sensor's rate."""

    sim_time_s: float
    step: int  # decision step the robot is executing
    pose: Pose2D
    coverage: float


@dataclass(frozen=True)
class RunStart:
    """Written first: everything needed to interpret and reproduce the run."""

    config: Mapping[str, Any]  # RunConfig.to_dict()
    plan_json: str  # the floor plan file's text, verbatim
    geometry: GridGeometry  # placement of the map grid
    metrics: tuple[str, ...]  # metric names computed at every step
    record_schema_version: str = RECORD_SCHEMA_VERSION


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
class RunSummary:
    """Written last."""

    status: RunStatus
    exploration_time_s: float  # simulated
    coverage: float
    decision_steps: int
    path_length_m: float
    wall_time_s: float
