"""Recompute every logged metric value offline, from the MCAP log alone.

For each decision step the log holds the map (log-odds + observed), the prediction patches,
the viewpoint positions and every metric's best value and yaw. Recomputing them through
explorer's pure metric functions and comparing is the check that the log is complete and
lossless: on a log written by this version the values agree bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from explorer.config import RunConfig
from explorer.metrics import BeamModel, evaluate_positions
from explorer.metrics.prediction_map import decision_layers
from recorder import LogData, read_log


@dataclass(frozen=True)
class StepCheck:
    """One metric at one step: how far the recomputed values are from the logged ones."""

    step: int
    metric: str
    viewpoints: int
    max_abs_diff: float  # of the best value over yaws
    yaw_mismatches: int  # positions whose best yaw differs (I_n: not recomputed)


def recompute_log(log: LogData) -> list[StepCheck]:
    config = RunConfig.from_dict(dict(log.start.config))
    model = BeamModel.from_config(config.sensor, config.mapping, config.planner)
    g = log.start.geometry
    checks = []
    for step in log.steps:
        vp = step.viewpoints
        if vp.count == 0:
            continue
        layers = decision_layers(step.log_odds, step.observed, step.prediction)
        uv = np.stack(
            [
                (vp.xy_m[:, 0] - g.origin_x_m) / g.resolution_m,
                (vp.xy_m[:, 1] - g.origin_y_m) / g.resolution_m,
            ],
            axis=1,
        )
        table = evaluate_positions(layers, uv, list(vp.values), model)
        for name, logged in vp.values.items():
            best = table[name].max(axis=1)
            yaw = np.argmax(table[name], axis=1)
            mismatches = 0 if name == "I_n" else int((yaw != vp.yaw_index[name]).sum())
            checks.append(
                StepCheck(
                    step=step.step,
                    metric=name,
                    viewpoints=vp.count,
                    max_abs_diff=float(np.max(np.abs(best - logged))),
                    yaw_mismatches=mismatches,
                )
            )
    return checks


def verify_table(path: Path) -> pl.DataFrame:
    """Per metric: steps checked, viewpoints, worst difference and yaw mismatches."""
    checks = recompute_log(read_log(path))
    df = pl.DataFrame(
        [c.__dict__ for c in checks],
        schema={
            "step": pl.Int64,
            "metric": pl.String,
            "viewpoints": pl.Int64,
            "max_abs_diff": pl.Float64,
            "yaw_mismatches": pl.Int64,
        },
    )
    return df.group_by("metric", maintain_order=True).agg(
        pl.len().alias("steps"),
        pl.col("viewpoints").sum(),
        pl.col("max_abs_diff").max(),
        pl.col("yaw_mismatches").sum(),
    )
