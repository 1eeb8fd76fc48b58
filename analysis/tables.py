"""Table II of the paper from run rows: exploration time mean (std) per environment x method."""

from __future__ import annotations

import polars as pl

from explorer.config import METHODS


def exploration_table(runs: pl.DataFrame) -> pl.DataFrame:
    """Aggregate runs by (env, method): n, finished, time mean/std, coverage, t90/t95, path."""
    return (
        runs.group_by("env", "method")
        .agg(
            pl.len().alias("n"),
            (pl.col("status") == "finished").sum().alias("finished"),
            pl.col("exploration_time_s").mean().alias("time_mean_s"),
            pl.col("exploration_time_s").std().alias("time_std_s"),
            pl.col("coverage").min().alias("coverage_min"),
            pl.col("coverage").mean().alias("coverage_mean"),
            pl.col("time_to_90_s").mean().alias("t90_mean_s"),
            pl.col("time_to_95_s").mean().alias("t95_mean_s"),
            pl.col("path_length_m").mean().alias("path_mean_m"),
        )
        .with_columns(
            pl.col("method")
            .replace_strict({m: i for i, m in enumerate(METHODS)}, default=len(METHODS))
            .alias("_order")
        )
        .sort("env", "_order")
        .drop("_order")
    )


def format_markdown(table: pl.DataFrame) -> str:
    """Markdown: one row per env, one column per method, "mean (std)"; best mean in bold."""
    methods = [m for m in METHODS if m in set(table["method"])]
    lines = [
        "| env | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for env in sorted(set(table["env"])):
        sub = table.filter(pl.col("env") == env)
        best = sub["time_mean_s"].min()
        cells = []
        for m in methods:
            row = sub.filter(pl.col("method") == m)
            if row.is_empty():
                cells.append("-")
                continue
            mean = float(row["time_mean_s"][0])
            std = row["time_std_s"][0]
            text = f"{mean:.1f} ({float(std):.1f})" if std is not None else f"{mean:.1f}"
            cells.append(f"**{text}**" if mean == best else text)
        lines.append(f"| {env} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_details(table: pl.DataFrame) -> str:
    """Markdown: every aggregate column, one row per (env, method)."""
    cols = [
        ("env", "{}"),
        ("method", "{}"),
        ("n", "{}"),
        ("finished", "{}"),
        ("time_mean_s", "{:.1f}"),
        ("time_std_s", "{:.1f}"),
        ("coverage_min", "{:.4f}"),
        ("t90_mean_s", "{:.1f}"),
        ("t95_mean_s", "{:.1f}"),
        ("path_mean_m", "{:.1f}"),
    ]
    lines = ["| " + " | ".join(c for c, _ in cols) + " |", "|" + "---|" * len(cols)]
    for row in table.iter_rows(named=True):
        cells = []
        for c, fmt in cols:
            v = row[c]
            cells.append("-" if v is None else fmt.format(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
