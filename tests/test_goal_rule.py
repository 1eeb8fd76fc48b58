"""One goal rule: the planner and the analysis call explorer.planning.choose_goal, and over
random score tables (ties and NaN included) their two paths choose the same viewpoint."""

from __future__ import annotations

import math

import numpy as np

import analysis.frames
import explorer.planning
from analysis.frames import metric_choice
from explorer.config import RunConfig
from explorer.mapping.grid import GridGeometry
from explorer.planning.decision import _choose_goal
from explorer.planning.goal import choose_goal
from explorer.records import ViewpointSet


def _contract(frontier: np.ndarray, value: np.ndarray, cost: np.ndarray, lam: float) -> int:
    """docs/method.md section 4.4 written out: V_i = first maximum of the frontier's values,
    U = I exp(-lambda cost), the largest U wins, the lower frontier index on ties."""
    best_k, best_u = -1, -math.inf
    for f in sorted(set(frontier.tolist())):
        idx = [k for k in range(len(frontier)) if frontier[k] == f]
        k = idx[int(np.argmax(value[idx]))]
        u = float(value[k]) * math.exp(-lam * float(cost[k]))
        if best_k < 0 or u > best_u:
            best_k, best_u = k, u
    return best_k


def test_the_analysis_uses_the_planners_rule_not_a_copy() -> None:
    assert analysis.frames.choose_goal is explorer.planning.choose_goal is choose_goal


def test_planner_and_analysis_choose_the_same_goal_on_random_tables() -> None:
    rng = np.random.default_rng(22)
    geometry = GridGeometry(0.0, 0.0, 0.1, 40, 40)
    config = RunConfig(env_path="unused.json", method="I_m")
    lam = config.planner.distance_weight_per_m
    for trial in range(400):
        n = int(rng.integers(0, 12))
        frontier = np.sort(rng.integers(0, 4, n)).astype(np.int32)
        if trial % 3 == 0:  # ties: few distinct values and costs
            value = rng.integers(0, 3, n).astype(np.float64)
            dist_cells = rng.integers(0, 3, (40, 40)).astype(np.float64)
        else:
            value = rng.random(n)
            dist_cells = rng.random((40, 40)) * 30.0
        if trial % 5 == 0 and n:  # a metric that failed somewhere
            value[rng.integers(0, n)] = np.nan
        ij = rng.integers(0, 40, (n, 2))
        xy = np.stack(geometry.cell_centers_m(ij[:, 0], ij[:, 1]), axis=1).reshape(-1, 2)
        cost = np.asarray(geometry.metres(dist_cells[ij[:, 0], ij[:, 1]]), np.float64)
        vp = ViewpointSet(
            xy_m=xy,
            frontier_index=frontier,
            values={"I_m": value},
            yaw_index={"I_m": np.zeros(n, np.int8)},
        )
        goal = _choose_goal(vp, dist_cells, geometry, config)
        planner = -1 if goal is None else goal.viewpoint_index
        assert planner == metric_choice(frontier, value, cost, lam), trial
        assert planner == _contract(frontier, value, cost, lam), trial
        if goal is not None:
            assert goal.frontier_index == frontier[planner]
            assert goal.path_cost_m == cost[planner]


def test_ties_go_to_the_lower_frontier_and_the_first_viewpoint() -> None:
    frontier = np.array([0, 0, 1, 1])
    value = np.array([2.0, 2.0, 2.0, 1.0])
    choice = choose_goal(frontier, value, lambda k: 1.0, distance_weight_per_m=0.05)
    assert choice is not None and (choice.viewpoint_index, choice.frontier_index) == (0, 0)
    assert choose_goal(frontier[:0], value[:0], lambda k: 0.0, distance_weight_per_m=0.05) is None


def test_nan_values_follow_the_stated_rule() -> None:
    # A NaN value is its frontier's best viewpoint; a NaN utility never beats a number...
    frontier = np.array([0, 1, 1])
    value = np.array([0.5, 1.0, np.nan])
    choice = choose_goal(frontier, value, lambda k: 0.0, distance_weight_per_m=0.05)
    assert choice is not None and choice.viewpoint_index == 0
    # ...and a number never beats a NaN utility that was best first.
    value = np.array([np.nan, 1.0, 2.0])
    choice = choose_goal(frontier, value, lambda k: 0.0, distance_weight_per_m=0.05)
    assert choice is not None and choice.viewpoint_index == 0


def test_the_offline_comparison_values_frontiers_at_the_planners_viewpoints() -> None:
    """analysis.compare.frontier_values picks each frontier's viewpoint by the goal rule's own
    function (ties and NaN included), so its best frontier is choose_goal's."""
    import polars as pl

    from analysis import compare
    from analysis.frames import VIEWPOINT_SCHEMA
    from explorer.planning.goal import best_viewpoints

    rng = np.random.default_rng(27)
    lam = 0.1
    rows = []
    expected = {}
    for step in range(200):
        n = int(rng.integers(1, 10))
        frontier = np.sort(rng.integers(0, 4, n))
        value = rng.integers(0, 3, n).astype(np.float64) if step % 2 else rng.random(n)
        if step % 5 == 0:
            value[rng.integers(0, n)] = np.nan
        cost = rng.integers(0, 3, n).astype(np.float64)
        utility = value * np.exp(-lam * cost)
        goal = choose_goal(frontier, value, cost.__getitem__, distance_weight_per_m=lam)
        assert goal is not None
        expected[step] = (goal, dict(best_viewpoints(frontier, value)), utility)
        for k in range(n):
            rows.append(
                {
                    **{c: None for c in VIEWPOINT_SCHEMA},
                    "log": "x",
                    "step": step,
                    "viewpoint": k,
                    "frontier": int(frontier[k]),
                    "metric": "I_m",
                    "value": float(value[k]),
                    "path_cost_m": float(cost[k]),
                    "utility": float(utility[k]),
                }
            )
    vp = pl.DataFrame(rows, schema=VIEWPOINT_SCHEMA).sample(fraction=1.0, shuffle=True, seed=1)
    fv = compare.frontier_values(vp)
    for step, (goal, best, utility) in expected.items():
        mine = fv.filter(pl.col("step") == step).sort("frontier")
        assert mine["frontier"].to_list() == sorted(best), step
        got = mine["frontier_utility"].to_numpy()
        want = np.array([utility[best[f]] for f in sorted(best)])
        assert np.array_equal(got, want, equal_nan=True), step
        # The first largest utility (a NaN best first wins, as in choose_goal) is the goal.
        top = -1
        for i, u in enumerate(got):
            if top < 0 or u > got[top]:
                top = i
        assert mine["frontier"][top] == goal.frontier_index, step
