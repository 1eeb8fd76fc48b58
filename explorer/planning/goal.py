"""The goal rule (docs/method.md section 4.4): the one copy the planner and the analysis call.

V_i is the best viewpoint of frontier i (first maximum of the metric's value among its
viewpoints); its utility is U = value * exp(-lambda * path cost in metres); the goal is the
frontier of largest U, ties going to the lower frontier index. Pure: arrays in, indices out.

Where values are NaN (a metric that failed on a viewpoint) the rule is numpy's and Python's,
stated here so that it is part of the contract: a NaN value is its frontier's best viewpoint
(``np.argmax`` returns the first NaN); a NaN utility never beats a number, and a number never
beats a NaN utility that was best first (``>`` is False either way).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GoalChoice:
    """The chosen viewpoint, its frontier, and the utility that chose it."""

    viewpoint_index: int
    frontier_index: int
    path_cost_m: float
    utility: float


def choose_goal(
    frontier_index: np.ndarray,
    value: np.ndarray,
    path_cost_m: Callable[[int], float],
    *,
    distance_weight_per_m: float,
) -> GoalChoice | None:
    """The goal among viewpoints: ``frontier_index`` (V,) int owner frontier of each viewpoint,
    ``value`` (V,) float64 the metric's value at its best yaw, ``path_cost_m(k)`` the path
    length in metres from the robot to viewpoint k (asked only for each frontier's best
    viewpoint). None when there is no viewpoint. Frontiers are visited in increasing index."""
    best: GoalChoice | None = None
    for f, k in best_viewpoints(frontier_index, value):
        cost_m = float(path_cost_m(k))
        utility = float(value[k]) * math.exp(-distance_weight_per_m * cost_m)
        if best is None or utility > best.utility:
            best = GoalChoice(k, f, cost_m, utility)
    return best


def best_viewpoints(frontier_index: np.ndarray, value: np.ndarray) -> list[tuple[int, int]]:
    """(frontier i, V_i) for every frontier, in increasing frontier index: V_i is the index of
    the first maximum of ``value`` among the frontier's viewpoints (the first NaN if it has
    one). :func:`choose_goal` values each frontier at these viewpoints; the offline
    comparison (``analysis.compare.frontier_values``) does too."""
    out: list[tuple[int, int]] = []
    for f in np.unique(frontier_index):
        idx = np.flatnonzero(frontier_index == f)
        out.append((int(f), int(idx[np.argmax(value[idx])])))
    return out
