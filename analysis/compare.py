"""Compare the metrics on the same decisions, from runs made with ``--score-all``.

At every decision of such a run each metric scored every viewpoint, so each metric's choice
can be replayed with the planner's rule (method section 4; :func:`analysis.frames.
metric_choice`): best viewpoint of each frontier by the metric's value, then the frontier of
highest utility ``value * exp(-lambda * path cost)``. From these:

- :func:`choices` -- per decision, the frontier each metric would have chosen;
- :func:`agreement` -- for each pair of metrics, the fraction of decisions they agree on;
- :func:`rank_correlations` -- Kendall's tau-b and Spearman's rho of two metrics' viewpoint
  values over one step's viewpoints, averaged over steps (a step where either metric is
  constant, e.g. I_n, leaves the pair undefined there);
- :func:`regret` -- what the run's goal frontier costs under every metric m: m's utility of
  its own choice minus m's utility of the run's frontier (each frontier valued at m's best
  viewpoint there), absolute and relative to the former. Zero where m agrees with the run.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from analysis.tables import methods_in
from explorer.planning import best_viewpoints


def decisions(viewpoints: pl.DataFrame, runs: pl.DataFrame) -> pl.DataFrame:
    """The viewpoint rows of the score-all runs among ``runs``, at steps with a goal."""
    ids = runs.filter(pl.col("score_all")).select("log", "env", "method")
    vp = viewpoints.join(ids, on="log")
    with_goal = vp.filter(pl.col("chosen")).select("log", "step").unique()
    return vp.join(with_goal, on=["log", "step"])


def frontier_values(vp: pl.DataFrame) -> pl.DataFrame:
    """Per (log, step, metric, frontier): the utility of the metric's best viewpoint there.

    The best viewpoint is the planner's (:func:`explorer.planning.best_viewpoints`, which
    :func:`explorer.planning.choose_goal` values frontiers at): the first maximum of the
    metric's value among the frontier's viewpoints in viewpoint order, NaN included, so that
    the offline comparison cannot drift from the goal rule."""
    schema = {
        "log": pl.String,
        "step": pl.Int64,
        "metric": pl.String,
        "frontier": pl.Int64,
        "frontier_utility": pl.Float64,
    }
    ordered = vp.sort("log", "step", "metric", "viewpoint")
    keys = ordered.select("log", "step", "metric")
    frontier = ordered["frontier"].to_numpy()
    value = ordered["value"].to_numpy().astype(np.float64)
    utility = ordered["utility"].to_numpy().astype(np.float64)
    starts = keys.with_row_index("_row").group_by("log", "step", "metric", maintain_order=True)
    groups = starts.agg(pl.col("_row").first().alias("start"), pl.len().alias("rows"))
    rows = []
    for log, step, metric, start, n in groups.iter_rows():
        part = slice(start, start + n)
        for f, k in best_viewpoints(frontier[part], value[part]):
            rows.append((log, step, metric, f, float(utility[start + k])))
    return pl.DataFrame(rows, schema=schema, orient="row")


def choices(vp: pl.DataFrame) -> pl.DataFrame:
    """Long: (log, env, method, step, metric, frontier, utility, run_frontier, frontiers) per
    decision x metric; ``frontiers`` counts the frontiers there were to choose from."""
    run = vp.filter(pl.col("chosen")).select(
        "log", "step", pl.col("frontier").alias("run_frontier")
    )
    run = run.unique(["log", "step"])
    own = vp.filter(pl.col("metric_choice")).select(
        "log", "env", "method", "step", "metric", "frontier", "utility"
    )
    # Frontiers with a viewpoint at the decision: with one, every metric agrees trivially.
    options = vp.group_by("log", "step").agg(pl.col("frontier").n_unique().alias("frontiers"))
    return (
        own.join(run, on=["log", "step"])
        .join(options, on=["log", "step"])
        .sort("log", "step", "metric")
    )


def choices_wide(chosen: pl.DataFrame) -> pl.DataFrame:
    """One row per decision: the run's frontier and one column per metric's choice."""
    metrics = methods_in(chosen, "metric")
    wide = chosen.pivot(
        on="metric", index=["log", "env", "method", "step", "run_frontier"], values="frontier"
    )
    return wide.select("log", "env", "method", "step", "run_frontier", *metrics)


def agreement(chosen: pl.DataFrame) -> pl.DataFrame:
    """Long (metric_a, metric_b, agreement, decisions): share of decisions choosing the same
    frontier, over the decisions where both metrics were scored."""
    a = chosen.select("log", "step", pl.col("metric").alias("metric_a"), pl.col("frontier"))
    b = chosen.select("log", "step", pl.col("metric").alias("metric_b"), pl.col("frontier"))
    pairs = a.join(b, on=["log", "step"], suffix="_b")
    return (
        pairs.group_by("metric_a", "metric_b")
        .agg(
            (pl.col("frontier") == pl.col("frontier_b")).mean().alias("agreement"),
            pl.len().alias("decisions"),
        )
        .sort("metric_a", "metric_b")
    )


def _step_correlations(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kendall's tau-b, Spearman's rho and "defined" of every metric pair of one step.

    ``values``: (M, V). tau-b from the signs of all V (V - 1) / 2 viewpoint pairs at once:
    (concordant - discordant) / sqrt(untied in a) / sqrt(untied in b), scipy's formula on the
    same integer counts; rho: Pearson's r of the average ranks. Defined where neither metric
    is constant over the step's viewpoints.
    """
    from scipy.stats import rankdata

    n_v = values.shape[1]
    i, j = np.triu_indices(n_v, 1)
    signs = np.sign(values[:, j] - values[:, i])  # (M, P), exact in {-1, 0, 1}
    untied = np.count_nonzero(signs, axis=1).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = (signs @ signs.T) / np.sqrt(untied)[:, None] / np.sqrt(untied)[None, :]
        rho = np.corrcoef(rankdata(values, axis=1))
    defined = np.ptp(values, axis=1) != 0
    return np.clip(tau, -1.0, 1.0), np.atleast_2d(rho), defined[:, None] & defined[None, :]


def rank_correlations(vp: pl.DataFrame) -> pl.DataFrame:
    """Long (metric_a, metric_b, kendall_tau, spearman_rho, steps): means over the steps where
    the pair is defined (at least 3 viewpoints scored by every metric of the step, neither
    metric constant)."""
    sums: dict[tuple[str, str], list[float]] = {}
    vp = vp.sort("log", "step", "viewpoint", "metric")
    groups = (
        vp.with_row_index("_row")
        .group_by("log", "step", maintain_order=True)
        .agg(
            pl.col("_row").first().alias("start"),
            pl.len().alias("rows"),
            pl.col("viewpoint").n_unique().alias("viewpoints"),
            pl.col("metric").unique().sort().alias("metrics"),
        )
    )
    all_values = vp["value"].to_numpy()
    for start, n_rows, n_v, names, *_ in groups.select(
        "start", "rows", "viewpoints", "metrics"
    ).iter_rows():
        if n_v < 3:
            continue
        if n_rows == n_v * len(names):  # every viewpoint has every metric (rows: viewpoint-major)
            values = all_values[start : start + n_rows].reshape(n_v, len(names)).T
        else:
            table = (
                vp.slice(start, n_rows)
                .pivot(on="metric", index="viewpoint", values="value")
                .drop("viewpoint")
            )
            names = table.columns
            values = table.to_numpy().T  # (M, V)
            values = values[:, np.isfinite(values).all(axis=0)]  # viewpoints every metric scored
            if values.shape[1] < 3:
                continue
        taus, rhos, defined = _step_correlations(values)
        for a_i, a in enumerate(names):
            for b_i in range(a_i, len(names)):
                if not defined[a_i, b_i]:
                    continue
                acc = sums.setdefault((a, names[b_i]), [0.0, 0.0, 0.0])
                acc[0] += 1.0 if a_i == b_i else float(taus[a_i, b_i])
                acc[1] += float(rhos[a_i, b_i])
                acc[2] += 1
    rows = []
    for (a, b), (tau, rho, n) in sums.items():
        for x, y in {(a, b), (b, a)}:
            rows.append((x, y, tau / n, rho / n, int(n)))
    schema = {
        "metric_a": pl.String,
        "metric_b": pl.String,
        "kendall_tau": pl.Float64,
        "spearman_rho": pl.Float64,
        "steps": pl.Int64,
    }
    return pl.DataFrame(rows, schema=schema, orient="row").sort("metric_a", "metric_b")


def regret(vp: pl.DataFrame) -> pl.DataFrame:
    """Per decision x metric: regret of the run's goal frontier under that metric."""
    chosen = choices(vp)
    fv = frontier_values(vp)
    run_value = chosen.join(
        fv.rename({"frontier": "run_frontier", "frontier_utility": "run_utility"}),
        on=["log", "step", "metric", "run_frontier"],
    )
    return run_value.with_columns(
        (pl.col("utility") - pl.col("run_utility")).alias("regret"),
    ).with_columns(
        pl.when(pl.col("utility") > 0)
        .then(pl.col("regret") / pl.col("utility"))
        .otherwise(0.0)
        .alias("relative_regret")
    )


def regret_summary(per_decision: pl.DataFrame) -> pl.DataFrame:
    """Per (env, run method, metric): decisions, mean relative and absolute regret, and the
    share of decisions where the metric agrees with the run (zero regret)."""
    return (
        per_decision.group_by("env", "method", "metric")
        .agg(
            pl.len().alias("decisions"),
            pl.col("relative_regret").mean().alias("relative_regret_mean"),
            pl.col("regret").mean().alias("regret_mean"),
            (pl.col("frontier") == pl.col("run_frontier")).mean().alias("agrees"),
        )
        .sort("env", "method", "metric")
    )


def square(long: pl.DataFrame, value: str, names: list[str]) -> np.ndarray:
    """(M, M) matrix of ``value`` indexed by ``names`` (NaN where a pair is missing)."""
    out = np.full((len(names), len(names)), np.nan)
    index = {n: i for i, n in enumerate(names)}
    for row in long.iter_rows(named=True):
        if row["metric_a"] in index and row["metric_b"] in index:
            out[index[row["metric_a"]], index[row["metric_b"]]] = row[value]
    return out
