"""The second pre-registered study (issue 28): its cells, times, means and paired tests.

The plan (``docs/results/why/plan.md``, fixed before its runs) varies one setting at a time from
the baseline and asks whether the setting changes PI_m's standing against I_n and I_m. This
module holds what the plan's "What is reported" and "Verdicts, fixed in advance" sections say,
as pure functions of the runs' times (loading is :mod:`analysis.why_load`, the effects and
verdicts :mod:`analysis.why_verdicts`, markdown and CSV :mod:`analysis.why_report`):

- :data:`CELLS`: every axis value of the plan with its folder and the settings its runs must
  have logged; axis 6 (the stopping rule) has no folder, it truncates the baseline's runs;
- :func:`means`: per (cell, env, criterion, method) n, finished, mean and sample std, with the
  runs counted at their end time (capped, stalled, or never reaching the criterion) marked;
- :func:`tests`: the reference (PI_m; for axis 5 ``PI_m (oracle)`` and ``PI_v (oracle)``) against
  each compared method, paired by seed: Wilcoxon signed-rank with its non-zero pairs beside the
  matched seeds, Holm within the plan's family (against I_n and I_m), the seeded percentile
  bootstrap interval of the mean of d = t_other - t_reference;
- the difference-in-differences effects, their verdicts and the headline check are in
  :mod:`analysis.why_verdicts`.

A seed missing from one member of a pair drops that pair; every table says how many pairs it
used.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from analysis import stats
from analysis.variants import label_order

ENVS = ("env1", "env2", "env3", "env4")
"""The plan's environments (``datasets/environments/envN.json``, by their stem)."""
METHODS = ("I_n", "I_m", "PI_m")
"""The methods of every cell but axis 5."""
ORACLE_METHODS = ("PI_m (oracle)", "PI_v (oracle)")
"""Axis 5's methods (``prediction.source = ground_truth``, row labels of analysis.variants)."""
COMPARED = ("I_n", "I_m")
"""The methods M of the plan's comparisons and verdicts."""
CRITERIA = {
    "exploration_time_s": "total exploration time",
    "time_to_95_s": "time to 95% coverage",
}
"""The plan's two criteria: column -> what it is."""
ALPHA = 0.05
RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
MARGIN_FRACTION = 0.10
"""The margin: this fraction of the baseline's mean total exploration time of I_n per env."""
STOP_LEVEL = 0.99
"""Axis 6: the run ends when observable coverage first reaches this."""
BASELINE = "baseline"
ORACLE = "oracle"
STOP = "stop99"

BASELINE_SETTINGS: Mapping[str, Any] = {
    "planner.distance_weight_per_m": 0.05,
    "planner.replanning": "at_goal",
    "planner.min_frontier_cells": 5,
    "sensor.wall_model": "raster",
    "sensor.range_noise_std_m": 0.02,
    "prediction.source": "network",
}
"""The plan's baseline values of the fields the axes vary (checked in every run's log)."""


@dataclass(frozen=True)
class Cell:
    """One axis value: its folder under the study root and what its runs must have logged."""

    name: str  # folder under the study root (run_why.sh); the stopping rule has none
    axis: int  # 0: the baseline; 1-6: the plan's axes
    value: str  # the axis value, in words
    settings: Mapping[str, Any] = field(default_factory=dict)  # beyond BASELINE_SETTINGS
    methods: tuple[str, ...] = METHODS
    derived: bool = False  # computed from the baseline's logs, no runs of its own

    @property
    def expected(self) -> dict[str, Any]:
        """Every checked field's value in this cell's runs."""
        return {**BASELINE_SETTINGS, **self.settings}

    @property
    def reference(self) -> tuple[str, ...]:
        """The methods compared against the others (PI_m; axis 5 both oracle rows)."""
        return ORACLE_METHODS if self.name == ORACLE else ("PI_m",)


AXIS_TITLES = {
    0: "Baseline",
    1: "1. Unit of lambda (planner.distance_weight_per_m)",
    2: "2. Replanning (planner.replanning = periodic, planner.replan_period_s)",
    3: "3. Minimum frontier size (planner.min_frontier_cells)",
    4: "4. Map realism (sensor.wall_model = segment, sensor.range_noise_std_m)",
    5: "5. Perfect predictor (prediction.source = ground_truth)",
    6: "6. Stopping rule (99% of the observable free area; baseline logs truncated)",
}

_PERIODIC = {"planner.replanning": "periodic"}
_SEGMENT = {"sensor.wall_model": "segment"}
CELLS = (
    Cell(BASELINE, 0, "the contract's defaults"),
    Cell("lambda0.5", 1, "0.5 per m", {"planner.distance_weight_per_m": 0.5}),
    Cell("lambda1.0", 1, "1.0 per m", {"planner.distance_weight_per_m": 1.0}),
    Cell("periodic3", 2, "T = 3 s", {**_PERIODIC, "planner.replan_period_s": 3.0}),
    Cell("periodic1", 2, "T = 1 s", {**_PERIODIC, "planner.replan_period_s": 1.0}),
    Cell("minfront15", 3, "15 cells", {"planner.min_frontier_cells": 15}),
    Cell("minfront30", 3, "30 cells", {"planner.min_frontier_cells": 30}),
    Cell("segment0.05", 4, "segment, 0.05 m", {**_SEGMENT, "sensor.range_noise_std_m": 0.05}),
    Cell("segment0.1", 4, "segment, 0.1 m", {**_SEGMENT, "sensor.range_noise_std_m": 0.1}),
    Cell(ORACLE, 5, "ground truth", {"prediction.source": "ground_truth"}, ORACLE_METHODS),
    Cell(STOP, 6, "99% observable", derived=True),
)
"""Every axis value of the plan, in the plan's axis order (run_why.sh runs them in another)."""

TIMES_SCHEMA = {
    "cell": pl.String,
    "env": pl.String,
    "method": pl.String,  # row label
    "seed": pl.Int64,
    "criterion": pl.String,  # a key of CRITERIA
    "t_s": pl.Float64,  # the criterion's value (simulated s)
    "finished": pl.Boolean,  # the run ended by its rule (axis 6: reached 99% observable)
    "at_end": pl.Boolean,  # counted at its end time (capped, stalled, criterion never reached)
    "log": pl.String,
}
"""One row per (counted run, criterion): what every table here is computed from."""


def cell_named(name: str) -> Cell:
    return next(c for c in CELLS if c.name == name)


# ---------------------------------------------------------------- means and the fastest


def means(times: pl.DataFrame) -> pl.DataFrame:
    """Per (cell, env, criterion, method): n, finished, at_end, mean and sample std."""
    return (
        times.group_by("cell", "env", "criterion", "method")
        .agg(
            pl.len().alias("n"),
            pl.col("finished").sum().alias("finished"),
            pl.col("at_end").sum().alias("at_end"),
            pl.col("t_s").mean().alias("mean_s"),
            pl.col("t_s").std(ddof=1).alias("std_s"),
            pl.col("seed").sort().cast(pl.String).str.join(" ").alias("seeds"),
        )
        .sort("cell", "env", "criterion", label_order(pl.col("method")))
    )


def per_seed(times: pl.DataFrame, cell: str, env: str, method: str, criterion: str) -> dict:
    """seed -> the criterion's value of one (cell, env, method) (several runs of a seed, which
    only a pooled selection can give, are averaged)."""
    sub = times.filter(
        (pl.col("cell") == cell)
        & (pl.col("env") == env)
        & (pl.col("method") == method)
        & (pl.col("criterion") == criterion)
    )
    grouped = sub.group_by("seed").agg(pl.col("t_s").mean())
    return {int(s): float(t) for s, t in grouped.iter_rows()}


# ---------------------------------------------------------------- paired tests


@dataclass(frozen=True)
class Comparison:
    """The reference of a cell against one method, possibly of another cell (axis 5 against
    the baseline), in a Holm family named by ``family``."""

    reference: str
    method: str
    method_cell: str
    family: str


def comparisons(cell: Cell) -> list[Comparison]:
    """The plan's comparisons of a cell. Axis 5: each oracle row against the baseline's I_n
    and I_m (one Holm family, as every other cell's) and against the baseline's network PI_m
    (a family of its own, uncorrected)."""
    out = []
    for ref in cell.reference:
        if cell.name == ORACLE:
            out += [Comparison(ref, m, BASELINE, "I_n, I_m") for m in COMPARED]
            out.append(Comparison(ref, "PI_m", BASELINE, "PI_m"))
        else:
            out += [Comparison(ref, m, cell.name, "I_n, I_m") for m in COMPARED]
    return out


def paired(other: Mapping[int, float], ref: Mapping[int, float]) -> tuple[list[int], np.ndarray]:
    """The seeds in both and d = other - ref over them (seed order)."""
    seeds = sorted(set(other) & set(ref))
    return seeds, np.array([other[s] - ref[s] for s in seeds], np.float64)


TESTS_SCHEMA = {
    "cell": pl.String,
    "env": pl.String,
    "criterion": pl.String,
    "reference": pl.String,  # the row label tested (PI_m; axis 5 an oracle row)
    "method": pl.String,  # compared against the reference
    "method_cell": pl.String,  # the cell whose runs of that method are used
    "family": pl.String,  # Holm family within (cell, env, criterion, reference)
    "reference_seeds": pl.Int64,  # seeds run of the reference
    "method_seeds": pl.Int64,  # seeds run of the method
    "pairs": pl.Int64,  # seeds in both: the pairs used
    "test_pairs": pl.Int64,  # non-zero differences: the pairs the signed-rank test used
    "reference_mean_s": pl.Float64,  # over the pairs
    "method_mean_s": pl.Float64,
    "mean_diff_s": pl.Float64,  # mean of d = t_method - t_reference (positive: reference faster)
    "ci_low_s": pl.Float64,
    "ci_high_s": pl.Float64,
    "wilcoxon_w": pl.Float64,
    "p_value": pl.Float64,
    "p_holm": pl.Float64,
    "significant": pl.Boolean,  # p_holm < alpha
}


def test_row(other: Mapping[int, float], ref: Mapping[int, float]) -> dict[str, Any]:
    """Wilcoxon and bootstrap of one comparison (no Holm yet)."""
    seeds, d = paired(other, ref)
    w, p = stats.wilcoxon(d)
    lo, hi = stats.bootstrap_ci(d, seed=BOOTSTRAP_SEED, resamples=RESAMPLES)
    return {
        "reference_seeds": len(ref),
        "method_seeds": len(other),
        "pairs": len(seeds),
        "test_pairs": int(np.count_nonzero(d)),
        "reference_mean_s": float(np.mean([ref[s] for s in seeds])) if seeds else math.nan,
        "method_mean_s": float(np.mean([other[s] for s in seeds])) if seeds else math.nan,
        "mean_diff_s": float(d.mean()) if len(d) else math.nan,
        "ci_low_s": lo,
        "ci_high_s": hi,
        "wilcoxon_w": w,
        "p_value": p,
    }


def with_holm(rows: list[dict[str, Any]], *, alpha: float = ALPHA) -> list[dict[str, Any]]:
    """Holm within each family (rows sharing cell, env, criterion, reference and family)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in rows:
        key = tuple(row[k] for k in ("cell", "env", "criterion", "reference", "family"))
        groups.setdefault(key, []).append(row)
    for family in groups.values():
        for row, p in zip(family, stats.holm([r["p_value"] for r in family]), strict=True):
            row["p_holm"] = p
            row["significant"] = bool(p < alpha) if not math.isnan(p) else False
    return rows


def tests(times: pl.DataFrame, cells: Iterable[Cell], envs: Sequence[str]) -> pl.DataFrame:
    """Every comparison of :func:`comparisons` per (cell, env, criterion) where the reference
    has runs (schema :data:`TESTS_SCHEMA`)."""
    rows = []
    for cell in cells:
        for env in envs:
            for criterion in CRITERIA:
                for c in comparisons(cell):
                    ref = per_seed(times, cell.name, env, c.reference, criterion)
                    if not ref:
                        continue
                    other = per_seed(times, c.method_cell, env, c.method, criterion)
                    rows.append(
                        {
                            "cell": cell.name,
                            "env": env,
                            "criterion": criterion,
                            "reference": c.reference,
                            "method": c.method,
                            "method_cell": c.method_cell,
                            "family": c.family,
                            **test_row(other, ref),
                        }
                    )
    return pl.DataFrame(with_holm(rows), schema=TESTS_SCHEMA)
