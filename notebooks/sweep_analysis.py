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
from analysis import compare
from analysis.aggregate import exploration_table, select_runs
from analysis.figures import coverage_curves, coverage_grid, plot_coverage, plot_matrices
from analysis.stats import paired_tests
from analysis.tables import details, methods_in, table2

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
# ### Paired statistics
#
# Trials are matched by seed (same start pose, same noise stream) across methods. Per
# environment: the Wilcoxon signed-rank test of PI_m against each other method, Holm-corrected
# within that family of six, and a seeded bootstrap 95% interval of the mean paired difference
# (method minus PI_m, simulated s). Three seeds cannot make any difference significant; the
# cell shows how the numbers come out, not a finding.

# %%
paired_tests(selection.counted).select(
    "env", "method", "pairs", "mean_diff_s", "ci_low_s", "ci_high_s", "p_value", "p_holm"
)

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
# metrics, so each metric's choice can be replayed with the planner's own rule
# (`analysis.compare`): its best viewpoint of each frontier, then the frontier of highest
# utility `I * exp(-lambda * path cost)`. Two metrics *agree* at a decision when they would have
# sent the robot to the same frontier. In the two-room fixture nearly every decision offers a
# single frontier, so frontier agreement is close to 1; the viewpoint a metric picks within the
# frontier (computed here from `load_viewpoints` directly) separates them.

# %%
vp = compare.decisions(frames.viewpoints, selection.counted)
chosen = compare.choices(vp)
metrics = methods_in(chosen, "metric")
wide = compare.choices_wide(chosen)
several = wide.join(frames.steps.select("log", "step", "frontiers"), on=["log", "step"])
print(
    f"{wide.height} decisions with a goal, from {wide['log'].n_unique()} runs; "
    f"{several.filter(pl.col('frontiers') > 1).height} of them with more than one frontier"
)
same_frontier = compare.square(compare.agreement(chosen), "agreement", metrics)

by_viewpoint = (
    vp.filter(pl.col("metric_choice"))
    .pivot(on="metric", index=["log", "step"], values="viewpoint")
    .select(metrics)
)
same_viewpoint = np.array(
    [[float((by_viewpoint[a] == by_viewpoint[b]).mean()) for b in metrics] for a in metrics]
)
pl.DataFrame(
    {"metric": metrics, **{b: same_viewpoint[:, j].round(3) for j, b in enumerate(metrics)}}
)

# %%
plot_matrices(
    [
        ("same goal frontier", same_frontier, metrics, metrics),
        ("same goal viewpoint", same_viewpoint, metrics, metrics),
    ],
    vmin=0.0,
    vmax=1.0,
    colorbar="share of decisions",
)

# %% [markdown]
# ## Rank correlation of the viewpoint scores
#
# Per decision, how similarly two metrics rank the candidate viewpoints: Kendall's tau-b and
# Spearman's rho of their values, averaged over the decisions with at least three viewpoints.
# I_n scores every viewpoint 1, so it has no ranking: its cells are undefined (dashes).

# %%
ranks = compare.rank_correlations(vp)
plot_matrices(
    [
        ("Kendall tau-b", compare.square(ranks, "kendall_tau", metrics), metrics, metrics),
        ("Spearman rho", compare.square(ranks, "spearman_rho", metrics), metrics, metrics),
    ],
    vmin=-1.0,
    vmax=1.0,
    colorbar="mean over decisions",
)

# %%
ranks.filter(pl.col("metric_a") < pl.col("metric_b")).sort("kendall_tau", descending=True)

# %% [markdown]
# ## Regret of each run's own choice under the other metrics
#
# For every decision and metric m: m's utility of its own choice minus m's utility of the
# frontier the run chose (each frontier valued at m's best viewpoint there), relative to the
# former; 0 where m agrees with the run. Rows: the run's method; columns: the judging metric;
# mean over the decisions. With a single frontier at all but one decision of the two-room
# fixture, this frontier-level regret is 0 nearly everywhere; on a larger plan (a `--score-all`
# sweep of `datasets/environments/env1.json`, say) it separates the metrics.

# %%
summary = compare.regret_summary(compare.regret(vp))
regret = summary.pivot(on="metric", index="method", values="relative_regret_mean")
regret = regret.join(
    pl.DataFrame({"method": metrics, "_order": list(range(len(metrics)))}), on="method"
).sort("_order")
regret.select("method", *[pl.col(m).round(3) for m in metrics])
