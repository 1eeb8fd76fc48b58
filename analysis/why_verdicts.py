"""The second study's verdicts (issue 28): the difference-in-differences effect and the
headline check, as docs/results/why/plan.md "Verdicts, fixed in advance" states them.

- :func:`difference_in_differences`: E = mean_k[(t_M,v,k - t_PIm,v,k) - (t_M,base,k -
  t_PIm,base,k)] over the seeds present in all four series, with its seeded percentile
  bootstrap 95% interval (positive: the axis value v helps PI_m relative to M);
- :func:`verdict`: supports / ruled out / against / inconclusive against the margin, 10% of the
  baseline's mean total exploration time of I_n in the environment (:func:`margins`);
- :func:`did_table`: both per (cell, env, criterion, M in {I_n, I_m}); axis 5 takes
  ``PI_m (oracle)`` in place of PI_m at v and the network PI_m at the baseline;
- :func:`headline`: where the paper's headline would come out (the reference among the fastest
  of the cell's methods and significantly faster, Holm, than both I_n and I_m).

The times frame and the paired tests are :mod:`analysis.why`'s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import polars as pl

from analysis import stats
from analysis.why import (
    BASELINE,
    BOOTSTRAP_SEED,
    COMPARED,
    CRITERIA,
    MARGIN_FRACTION,
    METHODS,
    ORACLE,
    RESAMPLES,
    Cell,
    per_seed,
)


@dataclass(frozen=True)
class DiD:
    """E = mean_k[(t_M,v,k - t_R,v,k) - (t_M,base,k - t_PIm,base,k)] and its interval."""

    seeds: tuple[int, ...]  # seeds present in all four
    estimate_s: float
    ci_low_s: float
    ci_high_s: float


def difference_in_differences(
    m_v: Mapping[int, float],
    r_v: Mapping[int, float],
    m_base: Mapping[int, float],
    r_base: Mapping[int, float],
    *,
    seed: int = BOOTSTRAP_SEED,
    resamples: int = RESAMPLES,
) -> DiD:
    """The plan's effect over the seeds present in all four series, with the percentile
    bootstrap 95% interval of its mean (resampling seeds, generator ``seed``)."""
    seeds = sorted(set(m_v) & set(r_v) & set(m_base) & set(r_base))
    d = np.array([(m_v[k] - r_v[k]) - (m_base[k] - r_base[k]) for k in seeds], np.float64)
    lo, hi = stats.bootstrap_ci(d, seed=seed, resamples=resamples)
    return DiD(tuple(seeds), float(d.mean()) if len(d) else math.nan, lo, hi)


SUPPORTS, RULED_OUT, AGAINST, INCONCLUSIVE = "supports", "ruled out", "against", "inconclusive"


def verdict(estimate_s: float, ci_low_s: float, ci_high_s: float, margin_s: float) -> str:
    """The plan's verdict, its rules tried in the plan's order (the first that holds):

    supports: the interval entirely above 0 and E > margin; ruled out: the whole interval
    within [-margin, +margin]; against: the interval entirely below 0; else inconclusive.
    (An interval below 0 but within the margin is "ruled out": the plan lists that rule first.)
    No pairs (NaN): "no pairs".
    """
    if any(math.isnan(x) for x in (estimate_s, ci_low_s, ci_high_s, margin_s)):
        return "no pairs"
    if ci_low_s > 0 and estimate_s > margin_s:
        return SUPPORTS
    if -margin_s <= ci_low_s and ci_high_s <= margin_s:
        return RULED_OUT
    if ci_high_s < 0:
        return AGAINST
    return INCONCLUSIVE


DID_SCHEMA = {
    "cell": pl.String,
    "env": pl.String,
    "criterion": pl.String,
    "M": pl.String,  # the method PI_m's standing is measured against
    "reference": pl.String,  # the reference at the axis value (PI_m; axis 5 PI_m (oracle))
    "pairs": pl.Int64,  # seeds present in all four series
    "seeds": pl.String,
    "effect_s": pl.Float64,  # E (positive: the setting helps the reference relative to M)
    "ci_low_s": pl.Float64,
    "ci_high_s": pl.Float64,
    "margin_s": pl.Float64,  # MARGIN_FRACTION x the baseline's mean total time of I_n
    "ci_above_0": pl.Boolean,
    "ci_within_margin": pl.Boolean,
    "ci_below_0": pl.Boolean,
    "verdict": pl.String,
    "note": pl.String,
}

ORACLE_NOTE = (
    "PI_m (oracle) in place of PI_m at the axis value, the network PI_m at the baseline; the "
    "oracle cell has no runs of M, so M's times at the axis value are the baseline's and "
    "E = mean_k(t_PIm,base,k - t_PIm(oracle),k) for either M (only the pairs may differ)"
)
STOP_NOTE = "the baseline's runs truncated at 99% observable coverage, against the same runs"


def margins(times: pl.DataFrame) -> dict[str, float]:
    """env -> the margin: MARGIN_FRACTION x the baseline's mean total time of I_n there."""
    sub = times.filter(
        (pl.col("cell") == BASELINE)
        & (pl.col("method") == "I_n")
        & (pl.col("criterion") == "exploration_time_s")
    )
    grouped = sub.group_by("env").agg(pl.col("t_s").mean())
    return {str(e): MARGIN_FRACTION * float(t) for e, t in grouped.iter_rows()}


def did_table(times: pl.DataFrame, cells: Iterable[Cell], envs: Sequence[str]) -> pl.DataFrame:
    """The effect and verdict per (cell but the baseline, env, criterion, M) where the cell
    has runs of its reference (schema :data:`DID_SCHEMA`)."""
    margin = margins(times)
    rows = []
    for cell in cells:
        if cell.name == BASELINE:
            continue
        ref = "PI_m (oracle)" if cell.name == ORACLE else "PI_m"
        m_cell = BASELINE if cell.name == ORACLE else cell.name
        note = ORACLE_NOTE if cell.name == ORACLE else (STOP_NOTE if cell.derived else "")
        for env in envs:
            for criterion in CRITERIA:
                r_v = per_seed(times, cell.name, env, ref, criterion)
                if not r_v:
                    continue
                r_base = per_seed(times, BASELINE, env, "PI_m", criterion)
                for m in COMPARED:
                    m_v = per_seed(times, m_cell, env, m, criterion)
                    m_base = per_seed(times, BASELINE, env, m, criterion)
                    did = difference_in_differences(m_v, r_v, m_base, r_base)
                    mg = margin.get(env, math.nan)
                    lo, hi = did.ci_low_s, did.ci_high_s
                    rows.append(
                        {
                            "cell": cell.name,
                            "env": env,
                            "criterion": criterion,
                            "M": m,
                            "reference": ref,
                            "pairs": len(did.seeds),
                            "seeds": " ".join(map(str, did.seeds)),
                            "effect_s": did.estimate_s,
                            "ci_low_s": lo,
                            "ci_high_s": hi,
                            "margin_s": mg,
                            "ci_above_0": bool(lo > 0),
                            "ci_within_margin": bool(-mg <= lo and hi <= mg),
                            "ci_below_0": bool(hi < 0),
                            "verdict": verdict(did.estimate_s, lo, hi, mg),
                            "note": note,
                        }
                    )
    return pl.DataFrame(rows, schema=DID_SCHEMA)


# ---------------------------------------------------------------- the headline check

HEADLINE_SCHEMA = {
    "cell": pl.String,
    "env": pl.String,
    "criterion": pl.String,
    "reference": pl.String,
    "fastest": pl.String,  # lowest mean among the cell's methods, all on a tie
    "fastest_mean_s": pl.Float64,
    "methods": pl.String,  # the methods the fastest is taken over
    "reference_fastest": pl.Boolean,
    "faster_than_I_n": pl.Boolean,  # significantly (Holm), mean d > 0
    "faster_than_I_m": pl.Boolean,
    "headline": pl.Boolean,  # all three: the paper's headline would come out here
}


def fastest(mean_of: Mapping[str, float]) -> list[str]:
    """The labels with the lowest mean, all of them on a tie ([] if none has a mean)."""
    finite = {k: v for k, v in mean_of.items() if not math.isnan(v)}
    if not finite:
        return []
    low = min(finite.values())
    return [k for k, v in finite.items() if v == low]


def cell_means(mean_table: pl.DataFrame, cell: Cell, env: str, criterion: str) -> dict:
    """label -> mean of the cell's methods (:func:`means` rows) in one env and criterion;
    axis 5 adds the baseline's I_n, I_m and PI_m, labelled ``M (baseline)``."""
    sub = mean_table.filter((pl.col("env") == env) & (pl.col("criterion") == criterion))
    out = {
        m: float(t)
        for m, t in sub.filter(pl.col("cell") == cell.name).select("method", "mean_s").iter_rows()
    }
    if cell.name == ORACLE:
        base = sub.filter((pl.col("cell") == BASELINE) & pl.col("method").is_in(METHODS))
        out |= {f"{m} (baseline)": float(t) for m, t in base.select("method", "mean_s").iter_rows()}
    return out


def headline(
    mean_table: pl.DataFrame, test_table: pl.DataFrame, cells: Iterable[Cell], envs: Sequence[str]
) -> pl.DataFrame:
    """Per (cell, env, criterion, reference run there): whether the paper's headline would
    come out (the reference among the fastest, :func:`fastest`, and significantly faster than
    I_n and I_m). Axis 5's methods are its oracle rows and the baseline's I_n, I_m, PI_m."""
    rows = []
    for cell in cells:
        for env in envs:
            for criterion in CRITERIA:
                mean_of = cell_means(mean_table, cell, env, criterion)
                best = fastest(mean_of)
                for ref in (r for r in cell.reference if r in mean_of):
                    t = test_table.filter(
                        (pl.col("cell") == cell.name)
                        & (pl.col("env") == env)
                        & (pl.col("criterion") == criterion)
                        & (pl.col("reference") == ref)
                        & pl.col("significant")
                        & (pl.col("mean_diff_s") > 0)
                    )
                    faster = {m: m in set(t["method"]) for m in COMPARED}
                    rows.append(
                        {
                            "cell": cell.name,
                            "env": env,
                            "criterion": criterion,
                            "reference": ref,
                            "fastest": ", ".join(best),
                            "fastest_mean_s": mean_of[best[0]] if best else math.nan,
                            "methods": ", ".join(mean_of),
                            "reference_fastest": ref in best,
                            "faster_than_I_n": faster["I_n"],
                            "faster_than_I_m": faster["I_m"],
                            "headline": ref in best and all(faster.values()),
                        }
                    )
    return pl.DataFrame(rows, schema=HEADLINE_SCHEMA)
