"""Tables of docs/results/counterfactual.md from the study's reports and parent logs.

    .venv/bin/python docs/results/counterfactual/summarise.py RUNS REPORTS > tables.md

RUNS: the study's folder (parents/ENV/METHOD/seedS/run.mcap); REPORTS: the rendered reports
(takeover/ENV/counterfactual.csv, swap/ENV/OWN/counterfactual.csv, report.sh). A swap or
takeover "exceeds its floor" when |cost| is more than twice the floor (the reseeded
replicates' std; with one replicate, its difference's magnitude). SE: the standard error of
the mean cost over a band's decisions (sample std / sqrt(n)), which treats the decisions as
independent (they are not: decisions of one run share its state), so it is only a guide. The
takeover table's "time left" is the mean time from the takeover decision to the end: the
parent's own method, and the metric that took over, from the same state."""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

import polars as pl

from recorder import read_log

# read as numbers even where a column is empty (a report without replicates has no floors)
_NUMBERS = {c: pl.Float64 for c in ("cost_s", "cost_95_s", "floor_s")}


def parents(runs: Path) -> str:
    lines = [
        "| env | method | seeds | decisions (mean) | exploration time | time to 90% | "
        "time to 95% | time to 99% |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for env in ("env2", "env4"):
        for m in ("I_n", "PI_m"):
            logs = [
                read_log(p) for p in sorted((runs / "parents" / env / m).glob("seed*/run.mcap"))
            ]
            s = [lg.summary for lg in logs]
            dec = statistics.fmean(sum(1 for st in lg.steps if st.goal is not None) for lg in logs)

            def mean(xs: list[float | None]) -> str:
                v = [x for x in xs if x is not None]
                return (
                    f"{statistics.fmean(v):.1f} ({statistics.stdev(v):.1f})" if len(v) > 1 else "-"
                )

            lines.append(
                f"| {env} | {m} | {len(logs)} | {dec:.1f} | "
                f"{mean([x.exploration_time_s for x in s])} | "
                f"{mean([x.end_game.time_to_90_s for x in s])} | "
                f"{mean([x.end_game.time_to_95_s for x in s])} | "
                f"{mean([x.end_game.time_to_99_s for x in s])} |"
            )
    return "\n".join(lines)


def swaps(reports: Path) -> str:
    lines = [
        "| env | parent | swapped to | coverage at the decision | decisions | "
        "skipped (same choice) | cost < 0 | cost > 0 | beyond 2 x floor | summed cost (s) | "
        "mean cost (SE) (s) | median cost (s) | median floor (s) | range (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env in ("env2", "env4"):
        for own in ("I_n", "PI_m"):
            f = reports / "swap" / env / own / "counterfactual.csv"
            if not f.is_file():
                continue
            d = pl.read_csv(f, schema_overrides=_NUMBERS)
            for label, part in (
                ("< 90%", d.filter(pl.col("coverage") < 0.90)),
                ("90-95%", d.filter((pl.col("coverage") >= 0.90) & (pl.col("coverage") < 0.95))),
                (">= 95%", d.filter(pl.col("coverage") >= 0.95)),
                ("all", d),
            ):
                if part.height == 0:
                    continue
                c = part.drop_nulls("cost_s")
                skipped = part.filter(pl.col("status") == "same choice").height
                fl = c.drop_nulls("floor_s")
                beyond = fl.filter(pl.col("cost_s").abs() > 2 * pl.col("floor_s")).height
                lines.append(
                    f"| {env} | {own} | {part['metric'][0]} | {label} | {part.height} | "
                    f"{skipped} | "
                    f"{c.filter(pl.col('cost_s') < 0).height} | "
                    f"{c.filter(pl.col('cost_s') > 0).height} | "
                    f"{beyond} of {fl.height} | {c['cost_s'].sum():+.1f} | "
                    f"{c['cost_s'].mean():+.1f} ({c['cost_s'].std() / c.height**0.5:.1f}) | "
                    f"{c['cost_s'].median():+.1f} | "
                    f"{fl['floor_s'].median() if fl.height else float('nan'):.1f} | "
                    f"{c['cost_s'].min():+.1f} to {c['cost_s'].max():+.1f} |"
                )
    return "\n".join(lines)


def takeovers(reports: Path) -> str:
    """Per environment, direction and coverage: the pooled share of the gap, from the report's
    own table (explog counterfactual, 'over seeds'), and the floors."""
    lines = [
        "| env | parent | taken over by | from the first decision at | seeds | "
        "time at the decision (s) | time left, own method (s) | time left, taken over (s) | "
        "mean cost (s) | median floor (s) | costs beyond 2 x floor |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env in ("env2", "env4"):
        f = reports / "takeover" / env / "counterfactual.csv"
        if not f.is_file():
            continue
        d = pl.read_csv(f, schema_overrides={**_NUMBERS, "first_above": pl.String})
        for own in ("PI_m", "I_n"):
            for thr in ("90%", "95%", "99%"):
                part = d.filter(
                    (pl.col("own") == own)
                    & pl.col("first_above").fill_null("").str.split(",").list.contains(thr)
                ).drop_nulls("cost_s")
                if part.height == 0:
                    continue
                fl = part.drop_nulls("floor_s")
                beyond = fl.filter(pl.col("cost_s").abs() > 2 * pl.col("floor_s")).height
                at = part["sim_time_s"].mean()
                lines.append(
                    f"| {env} | {own} | {part['metric'][0]} | {thr} | {part.height} | "
                    f"{at:.1f} | {part['parent_time_s'].mean() - at:.1f} | "
                    f"{part['branch_time_s'].mean() - at:.1f} | "
                    f"{part['cost_s'].mean():+.1f} | {fl['floor_s'].median():.1f} | "
                    f"{beyond} of {fl.height} |"
                )
    return "\n".join(lines)


if __name__ == "__main__":
    runs, reports = Path(sys.argv[1]), Path(sys.argv[2])
    print("## Parents\n")
    print(parents(runs))
    print("\n## Takeovers\n")
    print(takeovers(reports))
    print("\n## Swaps\n")
    print(swaps(reports))
