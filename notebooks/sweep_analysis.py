# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A sweep from its logs: Table II, Fig. 5 and the comparison of the metrics
#
# Everything below is computed from stored MCAP logs alone, through the public loaders of
# `analysis` (nothing is simulated). It runs on the committed sweep fixture
# `datasets/sweep_fixture/` (all seven methods x seeds 0-2 on the two-room test plan, every
# viewpoint scored with all seven metrics, `--score-all`; see `datasets/README.md`). Point
# `SWEEP` at your own sweep folder to analyse that instead.

# %%
from pathlib import Path

import numpy as np
import polars as pl
from matplotlib_inline.backend_inline import set_matplotlib_formats

import analysis
from analysis.aggregate import exploration_table, select_runs
from analysis.figures import coverage_curves, coverage_grid, plot_coverage
from analysis.tables import details, table2
from explorer.registry import SHIPPED_METRICS as METHODS
from explorer.registry import display_name

set_matplotlib_formats("png")  # figures inline (analysis draws them with the Agg backend)
pl.Config.set_tbl_cols(-1)  # show every column
pl.Config.set_tbl_width_chars(160)


def project_root(start: Path) -> Path:
    """The checkout holding datasets/ (the notebook may run from notebooks/ or the root)."""
    for folder in (start, *start.parents):
        if (folder / "datasets" / "sweep_fixture").is_dir():
            return folder
    raise FileNotFoundError("datasets/sweep_fixture not found above " + str(start))


SWEEP = project_root(Path.cwd().resolve()) / "datasets" / "sweep_fixture"
frames = analysis.load_frames(SWEEP)
runs = frames.runs
runs.select("env", "method", "seed", "status", "exploration_time_s", "coverage", "decision_steps")

# %% [markdown]
# ## Table II: exploration time
#
# Only runs that ran to their end count (finished; capped or stalled ones at their end time,
# marked with a dagger); interrupted, truncated, unreadable and duplicate runs are excluded and
# listed. Mean and sample standard deviation over the counted trials.

# %%
selection = select_runs(runs)
table = exploration_table(selection.counted)
print(table2(table).caption)
print()
print(table2(table).markdown())
print()
print(details(table).markdown())
print(f"\nexcluded runs: {len(selection.excluded)}")
selection.excluded

# %% [markdown]
# ## Fig. 5: coverage against simulated time
#
# Mean over the counted trials of each method, band = +- one sample standard deviation.

# %%
grid = coverage_grid(coverage_curves(frames, selection.counted), step_s=0.5)
fig = plot_coverage(grid)
fig

# %% [markdown]
# ## Which goal would each metric have chosen?
#
# With `--score-all` every candidate viewpoint of every decision is scored with all seven
# metrics. `load_viewpoints` gives one row per viewpoint x metric, with the utility
# `I * exp(-lambda * path cost)` and `metric_choice`: the viewpoint that metric would have
# chosen by the planner's own rule. Two metrics *agree* at a decision when they would have sent
# the robot to the same viewpoint (and, more coarsely, to the same frontier). In the two-room
# fixture most decisions offer one or two frontiers, so frontier agreement is high; the
# viewpoint a metric picks within a frontier separates them.

# %%
vp = frames.viewpoints
chosen_rows = vp.filter(pl.col("metric_choice")).select(
    "log", "step", "metric", "frontier", "viewpoint"
)
by_frontier = chosen_rows.pivot(on="metric", index=["log", "step"], values="frontier")
by_viewpoint = chosen_rows.pivot(on="metric", index=["log", "step"], values="viewpoint")
metrics = [m for m in METHODS if m in by_frontier.columns]
frontier_counts = frames.steps.select("log", "step", "frontiers")
several = by_frontier.join(frontier_counts, on=["log", "step"]).filter(pl.col("frontiers") > 1)
print(
    f"{len(by_frontier)} decisions with a goal, from {by_frontier['log'].n_unique()} runs; "
    f"{len(several)} of them with more than one frontier"
)


def agreement_matrix(choices: pl.DataFrame) -> np.ndarray:
    return np.array([[float((choices[a] == choices[b]).mean()) for b in metrics] for a in metrics])


same_viewpoint = agreement_matrix(by_viewpoint)
same_frontier = agreement_matrix(by_frontier)
pl.DataFrame(
    {"metric": metrics, **{b: same_viewpoint[:, j].round(3) for j, b in enumerate(metrics)}}
)

# %%
from analysis.figures import pyplot  # noqa: E402

plt = pyplot()
names = [display_name(m) for m in metrics]
fig, axes = plt.subplots(1, 2, figsize=(7.0, 3.3), constrained_layout=True)
for ax, matrix, title in (
    (axes[0], same_viewpoint, "same viewpoint"),
    (axes[1], same_frontier, "same frontier"),
):
    image = ax.imshow(matrix, vmin=0, vmax=1, cmap="viridis")
    ax.set_xticks(range(len(metrics)), names, rotation=45, ha="right")
    ax.set_yticks(range(len(metrics)), names)
    for i in range(len(metrics)):
        for j in range(len(metrics)):
            color = "black" if matrix[i, j] > 0.6 else "white"
            ax.text(j, i, f"{matrix[i, j]:.2f}", ha="center", va="center", fontsize=6, color=color)
    ax.set_title(f"Agreement: {title}")
fig.colorbar(image, ax=axes, label="fraction of decisions", shrink=0.8)
fig

# %% [markdown]
# ## Rank correlation of the viewpoint scores
#
# Per decision, how similarly two metrics rank the candidate viewpoints: Kendall's tau-b and
# Spearman's rho of their values, averaged over the decisions with at least three viewpoints.
# I_n scores every viewpoint 1, so it has no ranking and is left out.


# %%
def kendall_tau_b(x: np.ndarray, y: np.ndarray) -> float:
    """Kendall's tau-b (ties in either ranking handled), NaN when either is constant."""
    i, j = np.triu_indices(len(x), k=1)
    dx, dy = np.sign(x[i] - x[j]), np.sign(y[i] - y[j])
    n0 = len(i)
    tx, ty = int((dx == 0).sum()), int((dy == 0).sum())
    denom = np.sqrt(float(n0 - tx) * float(n0 - ty))
    return float((dx * dy).sum() / denom) if denom > 0 else float("nan")


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    rx = pl.Series(x).rank("average").to_numpy()
    ry = pl.Series(y).rank("average").to_numpy()
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


ranked = [m for m in metrics if m != "I_n"]
wide = vp.pivot(on="metric", index=["log", "step", "viewpoint"], values="value")
rows = []
for _key, group in wide.group_by("log", "step"):
    if len(group) < 3:
        continue
    for ia, a in enumerate(ranked):
        for b in ranked[ia + 1 :]:
            x, y = group[a].to_numpy(), group[b].to_numpy()
            rows.append(
                {"a": a, "b": b, "kendall": kendall_tau_b(x, y), "spearman": spearman(x, y)}
            )
correlation = (
    pl.DataFrame(rows)
    .group_by("a", "b")
    .agg(
        pl.len().alias("decisions"),
        pl.col("kendall").drop_nans().mean().alias("kendall_tau_b"),
        pl.col("spearman").drop_nans().mean().alias("spearman_rho"),
    )
    .sort("kendall_tau_b", descending=True)
)
correlation

# %% [markdown]
# ## Regret of each run's own choice under the other metrics
#
# At each decision, the utility the run's chosen viewpoint has under metric M, against the
# utility of the viewpoint M itself would have chosen: `regret = 1 - U_M(chosen) / U_M(M's
# choice)` (0: M would have done no better; the diagonal is 0 by construction). Rows: the
# run's method; columns: the metric that judges it; mean over decisions.

# %%
method_of = runs.select("log", "method")
judged = (
    vp.group_by("log", "step", "metric")
    .agg(
        pl.col("utility").filter(pl.col("chosen")).first().alias("u_chosen"),
        pl.col("utility").filter(pl.col("metric_choice")).first().alias("u_own"),
    )
    .filter(pl.col("u_own") > 0)
    .with_columns((1 - pl.col("u_chosen") / pl.col("u_own")).alias("regret"))
    .join(method_of, on="log")
)
regret = judged.pivot(on="metric", index="method", values="regret", aggregate_function="mean")
regret = regret.sort(pl.col("method").replace_strict({m: i for i, m in enumerate(METHODS)}))
regret.select("method", *[pl.col(m).round(3) for m in metrics if m in regret.columns])
