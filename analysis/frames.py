"""One log (a :class:`recorder.LogData`) into the four analysis frames, with fixed schemas.

Pure functions of the log: no file system, no cache (that is :mod:`analysis.loading`). The
frames carry no path column; the loader adds ``log`` so that a cached frame serves every copy
of the same bytes. Path costs of the viewpoints are not logged (only the goal's is): they are
recomputed here from the logged map with the planner's own functions, and the frame says
whether the recomputed cost of the run's goal matches the logged one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from analysis.observable import log_coverage_observable
from analysis.provenance import recorded_facts
from analysis.variants import method_label, variant_fixes
from explorer import registry
from explorer.config import RunConfig
from explorer.mapping.grid import GridGeometry
from explorer.metrics.prediction_map import decision_layers
from explorer.planning import choose_goal
from explorer.planning.decision import planning_field
from explorer.records import StepRecord, StepTimings
from recorder import LogData

TIMING_NAMES = tuple(f.name for f in dataclasses.fields(StepTimings))
"""Wall-clock timings of a decision step (one column each; null where the run had none)."""

RUN_SCHEMA: dict[str, Any] = {
    "log": pl.String,  # path of the log, as found
    "log_sha256": pl.String,  # content hash of the file: the cache key
    "env": pl.String,  # floor plan stem, e.g. env1
    "method": pl.String,  # row label: the metric that chose the goals, + variant tags
    "base_method": pl.String,  # the metric alone (analysis.variants)
    "seed": pl.Int64,
    "status": pl.String,  # finished, capped, stalled, interrupted, truncated, corrupt
    "truncated": pl.Boolean,  # file ends before its footer
    "problem": pl.String,  # why the log could not be read (status corrupt), else null
    "score_all": pl.Boolean,  # every viewpoint scored with every metric
    "metrics": pl.String,  # metrics scored at every step, comma-separated
    "config_hash": pl.String,  # sha256 of the resolved configuration (sorted JSON)
    "setup_hash": pl.String,  # the same without env, method, seed, score_all, weights path
    "code_version": pl.String,  # git commit (or source hash) of the code that wrote the log
    "weights": pl.String,  # sha256 of the prediction weights ("" if the run used none)
    "exploration_time_s": pl.Float64,  # simulated time at the end of the run
    "end_time_s": pl.Float64,  # simulated time of the last scan
    "coverage": pl.Float64,  # final coverage
    # observed free cells over the observable ones (analysis.observable), at the last step's map
    "coverage_observable": pl.Float64,
    "time_to_90_s": pl.Float64,  # first simulated time at 90% coverage (NaN if never)
    "time_to_95_s": pl.Float64,
    "time_to_99_s": pl.Float64,
    "decision_steps": pl.Int64,
    "path_length_m": pl.Float64,
    "wall_time_s": pl.Float64,
    "config_json": pl.String,  # the resolved configuration (sorted JSON): any field, by name
}
"""``load_runs``: one row per log found (unreadable ones too, as status ``corrupt``)."""

STEP_SCHEMA: dict[str, Any] = {
    "log": pl.String,
    "step": pl.Int64,
    "sim_time_s": pl.Float64,
    "coverage": pl.Float64,
    "x_m": pl.Float64,  # robot pose when deciding
    "y_m": pl.Float64,
    "yaw_rad": pl.Float64,
    "frontiers": pl.Int64,  # number of frontiers
    "viewpoints": pl.Int64,  # number of kept candidate positions
    "goal_frontier": pl.Int64,  # null on the final step (nothing left)
    "goal_viewpoint": pl.Int64,
    "goal_x_m": pl.Float64,
    "goal_y_m": pl.Float64,
    "goal_yaw_rad": pl.Float64,
    "information": pl.Float64,  # I(V_i) under the run's method
    "path_cost_m": pl.Float64,  # logged shortest-path length to the goal
    "utility": pl.Float64,  # I * exp(-lambda * cost)
    "path_waypoints": pl.Int64,
    # start, reached, cleared, shrunk, unseen, given_up, blocked, stuck, redecided
    "previous_goal_end": pl.String,
    **{name: pl.Float64 for name in TIMING_NAMES},
}
"""``load_steps``: one row per decision step. ``previous_goal_end`` is the logged reason
(``explorer.records.GoalEnd``); logs from before it was logged infer it (the rollout's reasons,
in its order of checks, named as logged): the robot stood within the goal tolerance of
the previous goal (reached), every cell of the previous goal frontier was observed
(cleared), it moved under 5 cm in its last 3 s (stuck), else the path was blocked."""

VIEWPOINT_SCHEMA: dict[str, Any] = {
    "log": pl.String,
    "step": pl.Int64,
    "viewpoint": pl.Int64,  # index into the step's viewpoints
    "frontier": pl.Int64,  # frontier the position was sampled for
    "x_m": pl.Float64,
    "y_m": pl.Float64,
    "metric": pl.String,  # the scoring metric of this row
    "value": pl.Float64,  # best value over the yaws
    "yaw_index": pl.Int64,  # yaw attaining it (index into 2*pi*j/n_yaws)
    "yaw_rad": pl.Float64,
    "path_cost_m": pl.Float64,  # recomputed from the logged map (the planner's distance field)
    "utility": pl.Float64,  # value * exp(-lambda * path_cost_m)
    "chosen": pl.Boolean,  # this viewpoint is the run's goal
    "metric_choice": pl.Boolean,  # the goal this row's metric would have chosen
    "cost_matches_log": pl.Boolean,  # recomputed cost of the run's goal == logged (per step)
}
"""``load_viewpoints``: one row per viewpoint x metric scored at the step."""

COVERAGE_SCHEMA: dict[str, Any] = {
    "log": pl.String,
    "sim_time_s": pl.Float64,
    "step": pl.Int64,  # decision step being executed
    "x_m": pl.Float64,
    "y_m": pl.Float64,
    "yaw_rad": pl.Float64,
    "coverage": pl.Float64,
}
"""``load_coverage``: one row per scan (10 Hz of simulated time)."""


def time_to_coverage(times_s: np.ndarray, coverage: np.ndarray, level: float) -> float:
    """First simulated time at which coverage reaches ``level`` (NaN if never)."""
    hit = np.flatnonzero(coverage >= level)
    return float(times_s[hit[0]]) if len(hit) else float("nan")


def config_hash(config: Mapping[str, Any]) -> str:
    """sha256 of the configuration as sorted, compact JSON: equal configurations, equal hash."""
    text = json.dumps(dict(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def setup_hash(config: Mapping[str, Any]) -> str:
    """sha256 of what compared runs must share: the configuration without env, method, seed,
    score_all, the weights path (weights are compared by their own hash) and the variant
    fields of :mod:`analysis.variants` (a variant has its own row label); the fields a
    variant run's variant fixes are read at the default run's values."""
    setup = {k: v for k, v in config.items() if k not in ("env_path", "method", "seed")}
    setup.pop("score_all", None)
    prediction = dict(setup.get("prediction") or {})
    prediction.pop("weights_path", None)
    setup["prediction"] = prediction
    for name, fixes in variant_fixes(config).items():  # own row label, not another setup
        head, _, leaf = name.partition(".")
        if isinstance(setup.get(head), Mapping):
            setup[head] = {k: v for k, v in setup[head].items() if k != leaf}
        for fixed, default in fixes.items():  # what the variant fixes counts as the default's
            f_head, _, f_leaf = fixed.partition(".")
            if isinstance(setup.get(f_head), Mapping):
                part = {k: v for k, v in setup[f_head].items() if k != f_leaf}
                setup[f_head] = part if default is None else {**part, f_leaf: default}
    return config_hash(setup)


def code_version(log: LogData) -> str:
    """A source hash where the log records one, else its git commit ("" if unknown)."""
    prov = recorded_facts(log)
    for key in ("source_sha256", "source_hash", "git_commit"):
        if prov.get(key):
            return str(prov[key])
    return ""


def weights_id(log: LogData) -> str:
    """sha256 of the weights the run loaded ("" if it used no prediction); else their path."""
    config = log.start.config
    if not (config.get("score_all") or log.start.method in registry.prediction_metrics()):
        return ""
    if dict(config.get("prediction", {})).get("source", "network") != "network":
        return ""  # the ground truth, no weights
    sha = recorded_facts(log).get("weights_sha256")
    if sha:
        return str(sha)
    return "path:" + str(dict(config.get("prediction", {})).get("weights_path", ""))


def run_row(log: LogData, *, sha256: str) -> dict[str, Any]:
    """The summary facts of one run (no ``log`` column: see the module docstring)."""
    config = log.start.config
    times = np.array([s.sim_time_s for s in log.scans], np.float64)
    cover = np.array([s.coverage for s in log.scans], np.float64)
    end_s = float(times[-1]) if len(times) else 0.0
    s = log.summary
    return {
        "log_sha256": sha256,
        "env": Path(str(config["env_path"])).stem,
        "method": method_label(log.start.method, config),
        "base_method": log.start.method,
        "seed": int(config["seed"]),
        "status": str(log.status),
        "truncated": bool(log.truncated),
        "problem": None,
        "score_all": bool(config.get("score_all", False)),
        "metrics": ",".join(log.start.metrics),
        "config_hash": config_hash(config),
        "setup_hash": setup_hash(config),
        "code_version": code_version(log),
        "weights": weights_id(log),
        "exploration_time_s": s.exploration_time_s if s else end_s,
        "end_time_s": end_s,
        "coverage": s.coverage if s else (float(cover[-1]) if len(cover) else 0.0),
        "coverage_observable": log_coverage_observable(log),
        "time_to_90_s": time_to_coverage(times, cover, 0.90),
        "time_to_95_s": time_to_coverage(times, cover, 0.95),
        "time_to_99_s": time_to_coverage(times, cover, 0.99),
        "decision_steps": s.decision_steps if s else len(log.steps),
        "path_length_m": s.path_length_m if s else float("nan"),
        "wall_time_s": s.wall_time_s if s else float("nan"),
        "config_json": json.dumps(config, sort_keys=True),
    }


def _goal_end(log: LogData, prev: StepRecord, cur: StepRecord, config: RunConfig) -> str:
    goal = prev.goal
    if goal is None:
        return "reached"
    if math.hypot(cur.pose.x_m - goal.pose.x_m, cur.pose.y_m - goal.pose.y_m) <= (
        config.planner.goal_tolerance_m + 1e-9
    ):
        return "reached"
    cells = prev.frontiers.cells_of(goal.frontier_index)
    if len(cells) and cur.observed[cells[:, 0], cells[:, 1]].all():
        return "cleared"
    window = int(round(3.0 / config.sensor.scan_period_s))
    xy = [(s.pose.x_m, s.pose.y_m) for s in log.scans if s.step == prev.step][-(window + 1) :]
    if len(xy) == window + 1 and math.dist(xy[0], xy[-1]) <= 0.05:
        return "stuck"
    return "blocked"


def steps_frame(log: LogData) -> pl.DataFrame:
    config = RunConfig.from_dict(dict(log.start.config))
    rows = []
    for k, st in enumerate(log.steps):
        g = st.goal
        rows.append(
            {
                "step": st.step,
                "sim_time_s": st.sim_time_s,
                "coverage": st.coverage,
                "x_m": st.pose.x_m,
                "y_m": st.pose.y_m,
                "yaw_rad": st.pose.yaw_rad,
                "frontiers": st.frontiers.count,
                "viewpoints": st.viewpoints.count,
                "goal_frontier": g.frontier_index if g else None,
                "goal_viewpoint": g.viewpoint_index if g else None,
                "goal_x_m": g.pose.x_m if g else None,
                "goal_y_m": g.pose.y_m if g else None,
                "goal_yaw_rad": g.pose.yaw_rad if g else None,
                "information": g.information if g else None,
                "path_cost_m": g.path_cost_m if g else None,
                "utility": g.utility if g else None,
                "path_waypoints": len(st.path_xy_m),
                "previous_goal_end": "start"
                if k == 0
                else (str(st.previous_goal_end) or _goal_end(log, log.steps[k - 1], st, config)),
                **{name: getattr(st.timings_s, name) for name in TIMING_NAMES},
            }
        )
    schema = {k: v for k, v in STEP_SCHEMA.items() if k != "log"}
    return pl.DataFrame(rows, schema=schema)


def _costs_m(st: StepRecord, geometry: GridGeometry, config: RunConfig) -> np.ndarray:
    """(V,) path length from the robot to each viewpoint, as the planner computed it."""
    layers = decision_layers(st.log_odds, st.observed, st.prediction)
    dist = planning_field(
        layers, geometry, st.pose, config, relaxed=st.relaxed_clearance
    ).dist_cells
    xy = st.viewpoints.xy_m
    ij = [geometry.world_to_cell(float(x), float(y)) for x, y in xy]
    return np.asarray(geometry.metres(np.array([dist[i, j] for i, j in ij], np.float64)))


def metric_choice(frontier: np.ndarray, value: np.ndarray, cost_m: np.ndarray, lam: float) -> int:
    """The viewpoint a metric would choose, by the planner's own goal rule
    (:func:`explorer.planning.choose_goal`, docs/method.md section 4) applied to any metric's
    values and the viewpoints' path costs; -1 if there is no viewpoint."""
    choice = choose_goal(frontier, value, lambda k: float(cost_m[k]), distance_weight_per_m=lam)
    return -1 if choice is None else choice.viewpoint_index


def viewpoints_frame(log: LogData) -> pl.DataFrame:
    config = RunConfig.from_dict(dict(log.start.config))
    geometry = log.start.geometry
    lam = config.planner.distance_weight_per_m
    n_yaws = config.planner.n_yaws
    frames = []
    for st in log.steps:
        vp = st.viewpoints
        if vp.count == 0:
            continue
        cost = _costs_m(st, geometry, config)
        chosen = np.zeros(vp.count, bool)
        matches = None
        if st.goal is not None:
            chosen[st.goal.viewpoint_index] = True
            matches = bool(np.isclose(cost[st.goal.viewpoint_index], st.goal.path_cost_m))
        for name, values in vp.values.items():
            value = np.asarray(values, np.float64)
            utility = value * np.exp(-lam * cost)
            choice = np.zeros(vp.count, bool)
            k = metric_choice(vp.frontier_index, value, cost, lam)
            if k >= 0 and st.goal is not None:
                choice[k] = True
            yaw = np.asarray(vp.yaw_index[name], np.int64)
            frames.append(
                {
                    "step": np.full(vp.count, st.step, np.int64),
                    "viewpoint": np.arange(vp.count, dtype=np.int64),
                    "frontier": vp.frontier_index.astype(np.int64),
                    "x_m": vp.xy_m[:, 0],
                    "y_m": vp.xy_m[:, 1],
                    "metric": [name] * vp.count,
                    "value": value,
                    "yaw_index": yaw,
                    "yaw_rad": 2 * math.pi * yaw / n_yaws,
                    "path_cost_m": cost,
                    "utility": utility,
                    "chosen": chosen,
                    "metric_choice": choice,
                    "cost_matches_log": [matches] * vp.count,
                }
            )
    schema = {k: v for k, v in VIEWPOINT_SCHEMA.items() if k != "log"}
    if not frames:
        return pl.DataFrame(schema=schema)
    return pl.concat([pl.DataFrame(f, schema=schema) for f in frames])


def coverage_frame(log: LogData) -> pl.DataFrame:
    schema = {k: v for k, v in COVERAGE_SCHEMA.items() if k != "log"}
    return pl.DataFrame(
        {
            "sim_time_s": [s.sim_time_s for s in log.scans],
            "step": [s.step for s in log.scans],
            "x_m": [s.pose.x_m for s in log.scans],
            "y_m": [s.pose.y_m for s in log.scans],
            "yaw_rad": [s.pose.yaw_rad for s in log.scans],
            "coverage": [s.coverage for s in log.scans],
        },
        schema=schema,
    )
