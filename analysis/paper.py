"""The paper's published numbers, for tables that put ours beside them.

Table II of the paper (exploration time in s, mean (std) over 10 trials, per environment and
method); its Table I is ``explorer.training.evaluate.PAPER_TABLE_I``. Our
environments are procedurally generated stand-ins named env1-env4 after the paper's Env 1-4;
they are not the paper's Gazebo worlds (docs/method.md section 2), so the pairing is by name.
"""

from __future__ import annotations

import polars as pl

from analysis.aggregate import exploration_table, method_order, select_runs
from analysis.tables import fmt

PAPER_TABLE2: dict[str, dict[str, tuple[float, float]]] = {
    "env1": {
        "PI_m": (157.54, 18.30),
        "PI_v": (174.42, 31.57),
        "PI_var1": (201.12, 25.80),
        "PI_var2": (236.53, 29.96),
        "I_m": (269.91, 17.44),
        "I_v": (233.11, 16.79),
        "I_n": (282.33, 55.27),
    },
    "env2": {
        "PI_m": (155.68, 9.76),
        "PI_v": (160.82, 15.73),
        "PI_var1": (190.85, 21.69),
        "PI_var2": (210.65, 26.19),
        "I_m": (210.33, 21.16),
        "I_v": (171.12, 10.81),
        "I_n": (208.32, 26.19),
    },
    "env3": {
        "PI_m": (183.09, 14.78),
        "PI_v": (195.92, 18.71),
        "PI_var1": (229.16, 40.52),
        "PI_var2": (266.38, 32.80),
        "I_m": (227.30, 23.93),
        "I_v": (208.67, 27.26),
        "I_n": (248.69, 10.82),
    },
    "env4": {
        "PI_m": (77.64, 9.02),
        "PI_v": (90.82, 19.74),
        "PI_var1": (113.21, 31.56),
        "PI_var2": (111.49, 13.23),
        "I_m": (98.18, 17.61),
        "I_v": (97.18, 16.02),
        "I_n": (109.88, 19.83),
    },
}
"""Table II of the paper: env -> method -> (mean, std) of the exploration time in s."""


def _rank(values: dict[str, float]) -> dict[str, int]:
    order = sorted(values, key=lambda m: values[m])
    return {m: k + 1 for k, m in enumerate(order)}


def table2_beside_paper(table: pl.DataFrame) -> list[str]:
    """Markdown: per env and method the paper's mean (std) and rank beside ours, with our
    finished count and times to 90/95/99% coverage and path length.

    ``table``: :func:`analysis.aggregate.exploration_table` of the counted runs.
    """
    lines = [
        "| env | method | paper mean (std) s | paper rank | ours mean (std) s | our rank | "
        "finished/n | t90 s | t95 s | t99 s | path m |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env in sorted(set(table["env"])):
        sub = table.filter(pl.col("env") == env).sort(method_order(pl.col("method")))
        paper = PAPER_TABLE2.get(env, {})
        ours = {r["method"]: r for r in sub.iter_rows(named=True)}
        paper_rank = _rank({m: paper[m][0] for m in paper if m in ours})
        our_rank = _rank({m: r["time_mean_s"] for m, r in ours.items()})
        for m, r in ours.items():
            p = paper.get(m)
            mark = lambda text, best: f"**{text}**" if best else text  # noqa: E731
            lines.append(
                "| "
                + " | ".join(
                    [
                        env,
                        m,
                        mark(f"{p[0]:.1f} ({p[1]:.1f})", paper_rank.get(m) == 1) if p else "-",
                        str(paper_rank.get(m, "-")),
                        mark(f"{r['time_mean_s']:.1f} ({r['time_std_s']:.1f})", our_rank[m] == 1),
                        str(our_rank[m]),
                        f"{r['finished']}/{r['n']}",
                        *(
                            fmt(r[c])
                            for c in ("t90_mean_s", "t95_mean_s", "t99_mean_s", "path_mean_m")
                        ),
                    ]
                )
                + " |"
            )
    return lines


def rank_agreement(table: pl.DataFrame) -> pl.DataFrame:
    """Per env: Kendall's tau-b between the paper's and our ordering of the methods' means, and
    whether the fastest method is the same."""
    from scipy.stats import kendalltau

    rows = []
    for env in sorted(set(table["env"])):
        sub = table.filter(pl.col("env") == env)
        paper = PAPER_TABLE2.get(env, {})
        methods = [m for m in sub["method"] if m in paper]
        if len(methods) < 2:
            continue
        ours = {r["method"]: r["time_mean_s"] for r in sub.iter_rows(named=True)}
        tau = kendalltau([paper[m][0] for m in methods], [ours[m] for m in methods]).statistic
        rows.append(
            {
                "env": env,
                "methods": len(methods),
                "kendall_tau": float(tau),
                "paper_fastest": min(methods, key=lambda m: paper[m][0]),
                "our_fastest": min(methods, key=lambda m: ours[m]),
            }
        )
    return pl.DataFrame(
        rows,
        schema={
            "env": pl.String,
            "methods": pl.Int64,
            "kendall_tau": pl.Float64,
            "paper_fastest": pl.String,
            "our_fastest": pl.String,
        },
    )


def beside_paper_markdown(runs: pl.DataFrame, source: str) -> str:
    """``table2_beside_paper.md``: Table II beside the paper's and the ordering agreement, from
    the headline runs (``source``: where they are, for the text)."""
    table = exploration_table(select_runs(runs).counted)
    agree = rank_agreement(table)
    lines = [
        "# Table II beside the paper's",
        "",
        f"Headline runs under `{source}`. Paper: its Table II (10 trials, Gazebo worlds). "
        "Ours: mean (sample std) of the exploration time over the counted trials, "
        "finished/n, mean times to 90/95/99% coverage and path length. Ranks: 1 = fastest "
        "mean in that environment; **bold**: the fastest.",
        "",
        *table2_beside_paper(table),
        "",
        "Ordering of the methods, ours against the paper's (Kendall's tau-b of the means; 1: the "
        "same order, -1: reversed):",
        "",
        "| env | methods | tau | paper fastest | our fastest |",
        "|---|---|---|---|---|",
        *(
            f"| {r['env']} | {r['methods']} | {r['kendall_tau']:+.2f} | {r['paper_fastest']} "
            f"| {r['our_fastest']} |"
            for r in agree.iter_rows(named=True)
        ),
        "",
    ]
    return "\n".join(lines)
