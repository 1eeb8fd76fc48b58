"""Fig. 5 of the paper: coverage against simulated time, mean over trials with a band."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from explorer.config import METHODS


def coverage_grid(curves: pl.DataFrame, *, step_s: float = 1.0) -> pl.DataFrame:
    """Resample each run's coverage onto a common time grid (a finished run stays at its end).

    Returns (env, method, t_s, mean, std, n) over the runs of each (env, method).
    """
    out = []
    for (env, method), group in curves.group_by("env", "method", maintain_order=True):
        t_end = float(group["sim_time_s"].to_numpy().max())
        grid = np.arange(0.0, t_end + step_s, step_s)
        runs = []
        for _, run in group.group_by("seed", maintain_order=True):
            t = run["sim_time_s"].to_numpy()
            c = run["coverage"].to_numpy()
            runs.append(np.interp(grid, t, c, left=c[0], right=c[-1]))
        stack = np.vstack(runs)
        out.append(
            pl.DataFrame(
                {
                    "env": env,
                    "method": method,
                    "t_s": grid,
                    "mean": stack.mean(axis=0),
                    "std": stack.std(axis=0),
                    "n": len(runs),
                }
            )
        )
    return pl.concat(out) if out else pl.DataFrame()


def plot_coverage(grid: pl.DataFrame, out: Path) -> Path:
    """One panel per environment, one line per method, band = +- one standard deviation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = sorted(set(grid["env"]))
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.4), squeeze=False)
    for ax, env in zip(axes[0], envs, strict=True):
        sub = grid.filter(pl.col("env") == env)
        for method in [m for m in METHODS if m in set(sub["method"])]:
            m = sub.filter(pl.col("method") == method)
            t, mean, std = m["t_s"].to_numpy(), m["mean"].to_numpy(), m["std"].to_numpy()
            (line,) = ax.plot(t, mean, label=method, lw=1.4)
            ax.fill_between(t, mean - std, mean + std, color=line.get_color(), alpha=0.15)
        ax.set_title(env)
        ax.set_xlabel("simulated time [s]")
        ax.set_ylim(0, 1.01)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("coverage")
    axes[0][-1].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)
    return out
