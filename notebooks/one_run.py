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
# # One run's decisions, step by step
#
# A decision step of an explog log holds what the planner saw (the log-odds map, the
# frontiers, every candidate viewpoint with its metric values) and what it chose (the goal,
# its path). This notebook replays one run of the committed sweep fixture from its log:
# the decisions as a table (`analysis.load_steps`), what every metric would have chosen at
# each of them (`analysis.load_viewpoints`), and the map of every step with the frontiers,
# the scored viewpoints and the chosen goal (`recorder.read_log`). Change `LOG` to look at
# another run.

# %%
from pathlib import Path

import numpy as np
import polars as pl
from matplotlib_inline.backend_inline import set_matplotlib_formats

import analysis
from analysis.figures import pyplot
from explorer.registry import SHIPPED_METRICS as METHODS
from explorer.registry import display_name
from recorder import read_log

set_matplotlib_formats("png")  # figures inline (analysis draws them with the Agg backend)
pl.Config.set_tbl_cols(-1)  # show every column
pl.Config.set_tbl_width_chars(160)


def project_root(start: Path) -> Path:
    """The checkout holding datasets/ (the notebook may run from notebooks/ or the root)."""
    for folder in (start, *start.parents):
        if (folder / "datasets" / "sweep_fixture").is_dir():
            return folder
    raise FileNotFoundError("datasets/sweep_fixture not found above " + str(start))


LOG = project_root(Path.cwd().resolve()) / "datasets/sweep_fixture/two_rooms/PI_m/seed1/run.mcap"
frames = analysis.load_frames(LOG, ["runs", "steps", "viewpoints"])
run = frames.runs.row(0, named=True)
print(
    f"{run['env']}, {run['method']}, seed {run['seed']}: {run['status']} after "
    f"{run['exploration_time_s']:.1f} s simulated, coverage {run['coverage']:.4f}, "
    f"{run['decision_steps']} decisions"
)

# %% [markdown]
# ## The decisions
#
# `previous_goal_end` says why the robot stopped pursuing the previous goal; `information`,
# `path_cost_m` and `utility` are those of the chosen viewpoint under the run's own metric
# (the final step has no goal: nothing reachable was left).

# %%
frames.steps.select(
    "step",
    "sim_time_s",
    "coverage",
    "frontiers",
    "viewpoints",
    "goal_frontier",
    "information",
    "path_cost_m",
    "utility",
    "previous_goal_end",
    "step_s",
)

# %% [markdown]
# ## What every metric would have chosen
#
# The frontier each metric's best viewpoint belongs to, at each decision (the run's own metric
# always agrees with the goal it chose).

# %%
would = (
    frames.viewpoints.filter(pl.col("metric_choice"))
    .pivot(on="metric", index="step", values="frontier")
    .join(frames.steps.select("step", "goal_frontier"), on="step")
    .sort("step")
)
would.select("step", "goal_frontier", *[m for m in METHODS if m in would.columns])

# %%
assert (would[run["method"]] == would["goal_frontier"]).all()

# %% [markdown]
# ## The map at every decision
#
# Grey: unknown; white: free; black: occupied (log-odds > 0). Coloured cells: the frontiers;
# dots: the candidate viewpoints, coloured by the run's metric (brighter = more information);
# the red star is the chosen goal, the red line the planned path, the blue arrow the robot.

# %%
log = read_log(LOG)
g = log.start.geometry
extent = (
    g.origin_x_m,
    g.origin_x_m + g.width * g.resolution_m,
    g.origin_y_m,
    g.origin_y_m + g.height * g.resolution_m,
)
plt = pyplot()
n = len(log.steps)
cols = min(n, 4)
rows = -(-n // cols)
fig, axes = plt.subplots(
    rows, cols, figsize=(2.2 * cols, 1.9 * rows), squeeze=False, constrained_layout=True
)
for ax in axes.flat[n:]:
    ax.axis("off")
method = run["method"]
for ax, st in zip(axes.flat, log.steps, strict=False):
    image = np.full(st.log_odds.shape, 0.6)
    image[st.observed & (st.log_odds <= 0)] = 1.0
    image[st.observed & (st.log_odds > 0)] = 0.0
    ax.imshow(
        image, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest"
    )
    for f in range(st.frontiers.count):
        cells = st.frontiers.cells_of(f)
        x = g.origin_x_m + (cells[:, 1] + 0.5) * g.resolution_m
        y = g.origin_y_m + (cells[:, 0] + 0.5) * g.resolution_m
        ax.scatter(x, y, s=2, marker="s", color=f"C{f % 10}", linewidths=0)
    vps = st.viewpoints
    if vps.count:
        ax.scatter(
            vps.xy_m[:, 0], vps.xy_m[:, 1], s=6, c=vps.values[method], cmap="viridis", linewidths=0
        )
    if st.goal is not None:
        ax.plot(st.path_xy_m[:, 0], st.path_xy_m[:, 1], color="red", lw=0.8)
        ax.scatter([st.goal.pose.x_m], [st.goal.pose.y_m], marker="*", s=40, color="red")
    p = st.pose
    ax.arrow(
        p.x_m, p.y_m, 0.3 * np.cos(p.yaw_rad), 0.3 * np.sin(p.yaw_rad), width=0.04, color="tab:blue"
    )
    ax.set_title(f"step {st.step}, t = {st.sim_time_s:.1f} s, cov {st.coverage:.2f}", fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
fig.suptitle(f"{run['env']}, {display_name(method)}, seed {run['seed']}", fontsize=9)
fig
