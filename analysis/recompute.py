"""Recompute every logged metric value offline, from the MCAP log alone.

For each decision step the log holds the map (log-odds + observed), the prediction patches,
the viewpoint positions and every metric's best value and yaw. Recomputing them through
explorer's pure metric functions and comparing is the check that the log is complete and
lossless: on a log written by this version the values agree bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from explorer import registry
from explorer.config import RunConfig
from explorer.errors import InputError
from explorer.metrics import BeamModel, evaluate_positions
from explorer.metrics.prediction_map import decision_layers
from explorer.registry import BeamMap
from recorder import LogData, read_log


@dataclass(frozen=True)
class StepCheck:
    """One metric at one step: how far the recomputed values are from the logged ones."""

    step: int
    metric: str
    viewpoints: int
    max_abs_diff: float  # of the best value over yaws
    yaw_mismatches: int  # positions whose best yaw differs (I_n: not recomputed)
    worst_viewpoint: int = -1  # the position of max_abs_diff (or of the first yaw mismatch)
    logged: float = float("nan")  # its logged best value
    recomputed: float = float("nan")  # and the recomputed one

    def failed(self, tolerance: float) -> bool:
        return bool(self.max_abs_diff > tolerance or self.yaw_mismatches > 0)

    def describe(self) -> str:
        """What differs, in words (for a failing check)."""
        k = self.worst_viewpoint
        return (
            f"step {self.step}, metric {self.metric}: viewpoint {k} recomputes to "
            f"{self.recomputed!r}, the log has {self.logged!r} (|diff| {self.max_abs_diff:.3g}"
            f"; {self.yaw_mismatches} of {self.viewpoints} best yaws differ)"
        )


def recompute_log(log: LogData) -> list[StepCheck]:
    try:
        config = RunConfig.from_dict(dict(log.start.config))
    except (TypeError, ValueError, KeyError) as exc:  # InputError is a ValueError
        raise InputError(f"{log.path}: the logged configuration is not valid ({exc})") from None
    model = BeamModel.from_config(config.sensor, config.mapping, config.planner)
    g = log.start.geometry
    checks = []
    for step in log.steps:
        vp = step.viewpoints
        if vp.count == 0:
            continue
        layers = decision_layers(step.log_odds, step.observed, step.prediction)
        uv = g.world_to_uv_array(vp.xy_m)
        table = evaluate_positions(layers, uv, list(vp.values), model)
        for name, logged in vp.values.items():
            best = table[name].max(axis=1)
            yaw = np.argmax(table[name], axis=1)
            # A beamless metric (I_n) is 1 at every yaw; its logged yaw faces the frontier.
            beamless = registry.get(name).beam_map is BeamMap.NONE
            wrong_yaw = np.zeros(vp.count, bool) if beamless else yaw != vp.yaw_index[name]
            diff = np.abs(best - logged)
            # NaN compares unequal to everything: a NaN on one side only is a difference.
            diff = np.where(np.isnan(best) & np.isnan(logged), 0.0, diff)
            diff = np.where(np.isnan(diff), np.inf, diff)
            worst = int(np.argmax(diff) if diff.max() > 0 else np.argmax(wrong_yaw))
            checks.append(
                StepCheck(
                    step=step.step,
                    metric=name,
                    viewpoints=vp.count,
                    max_abs_diff=float(diff.max()),
                    yaw_mismatches=int(wrong_yaw.sum()),
                    worst_viewpoint=worst,
                    logged=float(logged[worst]),
                    recomputed=float(best[worst]),
                )
            )
    return checks


def verify_table(log: Path | Sequence[StepCheck]) -> pl.DataFrame:
    """Per metric: steps checked, viewpoints, worst difference and yaw mismatches."""
    checks = recompute_log(read_log(log)) if isinstance(log, Path | str) else log
    df = pl.DataFrame(
        [
            {
                "step": c.step,
                "metric": c.metric,
                "viewpoints": c.viewpoints,
                "max_abs_diff": c.max_abs_diff,
                "yaw_mismatches": c.yaw_mismatches,
            }
            for c in checks
        ],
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


RECOMPUTE_TOLERANCE = 1e-9
"""Largest accepted difference when this machine's CPU model or its python, numpy or numba
version differs from the log's (another libm may round differently); 0 otherwise."""


@dataclass(frozen=True)
class Verification:
    """Every logged metric value of one log, recomputed; the first failing step, if any."""

    path: Path
    steps: int  # decision steps in the log
    steps_checked: int  # of them, steps with viewpoints (a final step has none)
    values_checked: int  # viewpoint x metric values recomputed
    complete: bool  # the log holds its footer and at least one step
    truncated: bool
    tolerance: float
    platform: tuple[str, ...]  # how this machine differs from the log's
    failure: StepCheck | None  # the first failing step (then metric, in logged order)
    checks: tuple[StepCheck, ...] = ()

    @property
    def ok(self) -> bool:
        return self.failure is None and self.complete

    def describe(self) -> str:
        """One line: ok / MISMATCH / PARTIAL, the log, and what was checked."""
        checked = f"{self.steps_checked} of {self.steps} steps checked"
        if self.failure is not None:
            return f"MISMATCH {self.path}: {self.failure.describe()} (tolerance {self.tolerance:g})"
        if not self.complete:
            why = "truncated" if self.truncated else "no decision steps"
            return f"PARTIAL {self.path}: {why}; {checked}, all recomputed"
        return (
            f"ok {self.path}: {checked}, {self.values_checked} values recomputed within "
            f"{self.tolerance:g}"
        )


def verify_log(log: LogData | Path | str, *, tolerance: float | None = None) -> Verification:
    """Recompute every logged metric value of a log and find the first step that differs.

    ``tolerance=None`` is 0 (bit for bit) on the log's platform and
    :data:`RECOMPUTE_TOLERANCE` where the CPU model or the python, numpy or numba version
    differ (the result lists them).
    """
    from analysis.provenance import NUMERIC_PACKAGES, platform_differences

    data = log if isinstance(log, LogData) else read_log(log)
    platform = platform_differences(data, NUMERIC_PACKAGES)
    if tolerance is None:
        tolerance = RECOMPUTE_TOLERANCE if platform else 0.0
    checks = recompute_log(data)
    failing = [c for c in checks if c.failed(tolerance)]
    return Verification(
        path=data.path,
        steps=len(data.steps),
        steps_checked=len({c.step for c in checks}),
        values_checked=sum(c.viewpoints for c in checks),
        complete=not data.truncated and data.summary is not None and len(data.steps) > 0,
        truncated=data.truncated,
        tolerance=tolerance,
        platform=platform,
        failure=min(failing, key=lambda c: c.step) if failing else None,
        checks=tuple(checks),
    )
