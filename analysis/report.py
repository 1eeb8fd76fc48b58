"""``explog analyze``: every table, statistic and figure of a folder of logs, and a report.

Everything is written into a temporary folder beside the report folder and moved into place
at the end, so a failure leaves no file half-written under its final name; an existing file
is only replaced with ``overwrite``. ``report.md`` embeds the figures (PNG) and states which
runs were excluded and why.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from analysis import compare, stats
from analysis.aggregate import Selection, exploration_table, select_runs
from analysis.figures import (
    FORMATS,
    coverage_curves,
    coverage_grid,
    plot_coverage,
    plot_matrices,
    save_figure,
)
from analysis.loading import Frames, find_logs, load_frames, warn
from analysis.tables import TextTable, details, fmt, methods_in, table2, write_atomic, write_table
from explorer.errors import InputError
from explorer.registry import display_name

PAIRED_CAPTION = (
    "Paired by seed within each environment: d = t_method - t_{ref} (exploration time, "
    "simulated s; d > 0: {ref} faster). Two-sided Wilcoxon signed-rank test of d, "
    "Holm-corrected within each environment's family of comparisons; 95% percentile bootstrap "
    "interval of the mean d (10,000 resamples of the pairs, seed 0); * p_holm < 0.05. "
    "pairs (test): matched seeds, and in brackets the non-zero differences the test used "
    "where it dropped zeros. With n pairs the smallest attainable p is 2/2^n."
)


@dataclass(frozen=True)
class Report:
    """What ``analyze`` wrote and what it left out."""

    out: Path
    files: tuple[Path, ...]
    selection: Selection
    logs: int


def _pairs(r: dict) -> str:
    """Matched seeds, and in brackets the pairs the signed-rank test used where it dropped
    zero differences."""
    n, used = r["pairs"], r["test_pairs"]
    return str(n) if used == n else f"{n} ({used})"


def paired_table(paired: pl.DataFrame) -> TextTable:
    rows = []
    for r in paired.iter_rows(named=True):
        star = "*" if r["significant"] else ""
        rows.append(
            [
                r["env"],
                r["method"],
                _pairs(r),
                f"{fmt(r['mean_diff_s'])} [{fmt(r['ci_low_s'])}, {fmt(r['ci_high_s'])}]",
                fmt(r["wilcoxon_w"], ".1f"),
                fmt(r["p_value"], ".4f"),
                fmt(r["p_holm"], ".4f") + star,
            ]
        )
    ref = paired["reference"][0] if len(paired) else stats.REFERENCE
    return TextTable(
        header=["env", "method", "pairs (test)", "mean d [95% CI] (s)", "W", "p", "p (Holm)"],
        rows=rows,
        caption=PAIRED_CAPTION.replace("{ref}", ref),
    )


def matrix_table(long: pl.DataFrame, value: str, names: list[str], caption: str) -> TextTable:
    m = compare.square(long, value, names)
    rows = [[a, *(fmt(v, ".2f") for v in m[i])] for i, a in enumerate(names)]
    return TextTable(header=["", *names], rows=rows, caption=caption)


def regret_table(summary: pl.DataFrame, metrics: list[str]) -> tuple[TextTable, Any]:
    """Rows: (env, run method); columns: mean relative regret under each metric."""
    keys = summary.select("env", "method").unique()
    keys = keys.sort(
        "env",
        pl.col("method").replace_strict(
            {m: i for i, m in enumerate(methods_in(summary))}, default=99
        ),
    )
    rows, matrix = [], []
    for env, method in keys.iter_rows():
        sub = summary.filter((pl.col("env") == env) & (pl.col("method") == method))
        values = []
        for m in metrics:
            hit = sub.filter(pl.col("metric") == m)["relative_regret_mean"]
            values.append(float(hit[0]) if len(hit) else float("nan"))
        matrix.append(values)
        n = max(sub["decisions"].to_list(), default=0)
        rows.append([env, method, str(n), *(fmt(v, ".3f") for v in values)])
    text = TextTable(
        header=["env", "run method", "decisions", *metrics],
        rows=rows,
        caption="Mean relative regret of the run's goal frontier under each metric m: "
        "(U_m of m's own choice - U_m of the run's frontier) / U_m of m's own choice, each "
        "frontier valued at m's best viewpoint there; 0 where m chose the same frontier.",
    )
    return text, np.array(matrix, dtype=float).reshape(len(rows), len(metrics))


@contextmanager
def staging(out: Path, *, overwrite: bool) -> Iterator[Path]:
    """A temporary folder whose files are moved into ``out`` when the block succeeds."""
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder; choose another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    try:
        yield tmp
        clashes = [out / p.name for p in tmp.iterdir() if (out / p.name).exists()]
        if clashes and not overwrite:
            raise InputError(
                f"{clashes[0]} already exists ({len(clashes)} report files would be "
                "replaced); pass --overwrite or choose another --out"
            )
        out.mkdir(exist_ok=True)
        for p in sorted(tmp.iterdir()):
            os.replace(p, out / p.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def check_out(out: Path, names: list[str], *, overwrite: bool) -> None:
    """Refuse early (before any work) when the report folder holds a report already."""
    if overwrite or not out.is_dir():
        return
    for name in names:
        if (out / name).exists():
            raise InputError(f"{out / name} already exists; pass --overwrite or another --out")


def _figures(fig: Any, stem: Path) -> list[Path]:
    paths = [save_figure(fig, stem.with_suffix(FORMATS[0]))]
    fig.set_layout_engine("none")  # laid out once: the other formats reuse the positions
    paths += [save_figure(fig, stem.with_suffix(s)) for s in FORMATS[1:]]
    import matplotlib.pyplot as plt

    plt.close(fig)
    return paths


def _markdown_section(title: str, text: TextTable) -> list[str]:
    return [f"## {title}", "", text.caption, "", text.markdown(), ""]


def analyze(
    runs_dir: Path,
    out: Path,
    *,
    overwrite: bool = False,
    allow_mixed: bool = False,
    cache_dir: Path | None = None,
    use_cache: bool = True,
    progress: bool = True,
    on_warning: Callable[[str], None] = warn,
    ground_truth: bool = True,
    realised_steps: bool = False,
) -> Report:
    """Load every log under ``runs_dir`` and write the report into ``out`` (module docstring)."""
    logs = find_logs(runs_dir)
    check_out(out, ["report.md", "table2.md"], overwrite=overwrite)
    frames = load_frames(
        logs, cache_dir=cache_dir, use_cache=use_cache, progress=progress, on_warning=on_warning
    )
    selection = select_runs(frames.runs, allow_mixed=allow_mixed)
    for line in selection.warnings:
        on_warning(line)
    if selection.counted.is_empty():
        raise InputError(f"no run under {runs_dir} ran to its end; nothing to analyze")
    stages = ["tables", "statistics", "comparison", "figures", "report"]
    bar: Any = None
    if progress:
        from explorer.progress import progress_bar

        bar = progress_bar(len(stages), desc="writing report", unit="part")
    with staging(out, overwrite=overwrite) as tmp:
        lines = _write_all(
            frames,
            selection,
            tmp,
            runs_dir=runs_dir,
            logs=len(logs),
            bar=bar,
            ground_truth=ground_truth,
            realised_steps=realised_steps,
            cache_dir=cache_dir,
        )
        write_atomic(tmp / "report.md", "\n".join(lines) + "\n")
        if bar is not None:
            bar.update(1)
            bar.close()
        names = sorted(p.name for p in tmp.iterdir())
    return Report(out=out, files=tuple(out / n for n in names), selection=selection, logs=len(logs))


def _write_all(
    frames: Frames,
    selection: Selection,
    tmp: Path,
    *,
    runs_dir: Path,
    logs: int,
    bar: Any,
    ground_truth: bool = True,
    realised_steps: bool = False,
    cache_dir: Path | None = None,
) -> list[str]:
    def tick() -> None:
        if bar is not None:
            bar.update(1)

    counted, excluded = selection.counted, selection.excluded
    table = exploration_table(counted)
    write_table(table2(table), table, tmp / "table2")
    write_table(details(table), table, tmp / "table2_details")
    excluded_text = TextTable(
        header=["log", "status", "reason"],
        rows=[[r["log"], r["status"], r["reason"]] for r in excluded.iter_rows(named=True)],
        caption="Runs left out of every table, statistic and figure.",
    )
    write_table(excluded_text, excluded, tmp / "excluded")
    lines = [
        f"# explog report: {runs_dir}",
        "",
        f"{logs} logs found under `{runs_dir}`; {len(counted)} counted, {len(excluded)} "
        "excluded. All standard deviations are sample standard deviations (ddof = 1).",
        "",
        "## Excluded runs",
        "",
    ]
    if excluded.is_empty():
        lines += ["None: every log ran to its end and is counted once.", ""]
    else:
        lines += [excluded_text.markdown(), ""]
    if selection.warnings:
        lines += ["Warnings:", "", *(f"- {w}" for w in selection.warnings), ""]
    lines += _markdown_section("Table II: exploration time", table2(table))
    lines += _markdown_section("Details", details(table))
    tick()

    paired = stats.paired_tests(counted)
    if not paired.is_empty():
        write_table(paired_table(paired), paired, tmp / "paired_stats")
        lines += _markdown_section(
            f"Paired statistics: {stats.REFERENCE} against each method", paired_table(paired)
        )
    else:
        lines += [
            "## Paired statistics",
            "",
            f"Not computed: no environment has {stats.REFERENCE} and another method.",
            "",
        ]
    tick()

    lines += _comparison(frames, counted, tmp)
    if ground_truth:
        from analysis import ground_truth as gt

        lines += gt.section(counted, tmp, cache_dir=cache_dir, steps_csv=realised_steps)
    tick()

    grid = coverage_grid(coverage_curves(frames, counted))
    _figures(plot_coverage(grid), tmp / "fig5_coverage")
    lines += [
        "## Fig. 5: coverage against simulated time",
        "",
        "Mean over the counted trials of each method; band: mean +- 1 sample std. A run that "
        "ended holds its final coverage. Also `fig5_coverage.svg` and `.pdf`.",
        "",
        "![Fig. 5](fig5_coverage.png)",
        "",
    ]
    tick()
    return lines


def _comparison(frames: Frames, counted: pl.DataFrame, tmp: Path) -> list[str]:
    vp = compare.decisions(frames.viewpoints, counted)
    title = "## Metric comparison (runs made with --score-all)"
    if vp.is_empty() or vp["metric"].n_unique() < 2:
        return [title, "", "Not computed: no counted run was made with --score-all.", ""]
    chosen = compare.choices(vp)
    metrics = methods_in(chosen, "metric")
    wide = compare.choices_wide(chosen)
    write_atomic(tmp / "comparison_choices.csv", wide.write_csv())
    n_dec = wide.height
    n_runs = wide["log"].n_unique()
    agree = compare.agreement(chosen)
    agree_text = matrix_table(
        agree,
        "agreement",
        metrics,
        f"Share of the {n_dec} decisions of {n_runs} --score-all runs at which two metrics "
        "choose the same goal frontier (each replayed with the planner's rule).",
    )
    write_table(agree_text, agree, tmp / "agreement")
    contested = chosen.filter(pl.col("frontiers") >= 2)
    n_contested = contested.select("log", "step").unique().height
    agree_panels = [
        ("all decisions", compare.square(agree, "agreement", metrics), metrics, metrics)
    ]
    contested_lines = [
        f"{n_contested} of the {n_dec} decisions had at least two frontiers to choose from; at "
        "the others every metric agrees trivially.",
        "",
    ]
    if n_contested:
        agree_c = compare.agreement(contested)
        agree_c_text = matrix_table(
            agree_c,
            "agreement",
            metrics,
            f"The same over the {n_contested} decisions with at least two frontiers.",
        )
        write_table(agree_c_text, agree_c, tmp / "agreement_contested")
        agree_panels.append(
            (
                "decisions with >= 2 frontiers",
                compare.square(agree_c, "agreement", metrics),
                metrics,
                metrics,
            )
        )
        contested_lines += [agree_c_text.caption, "", agree_c_text.markdown(), ""]
    ranks = compare.rank_correlations(vp)
    tau_text = matrix_table(
        ranks,
        "kendall_tau",
        metrics,
        "Kendall's tau-b of two metrics' viewpoint values within a step, mean over steps; "
        "- where undefined (a constant metric such as I_n).",
    )
    rho_text = matrix_table(
        ranks, "spearman_rho", metrics, "Spearman's rho, likewise (mean over steps)."
    )
    write_table(tau_text, ranks, tmp / "rank_correlation")
    write_atomic(
        tmp / "rank_correlation_spearman.md", rho_text.caption + "\n\n" + rho_text.markdown() + "\n"
    )
    write_atomic(tmp / "rank_correlation_spearman.tex", rho_text.latex())
    per_decision = compare.regret(vp)
    summary = compare.regret_summary(per_decision)
    regret_text, regret_matrix = regret_table(summary, metrics)
    write_table(regret_text, summary, tmp / "regret")
    write_atomic(tmp / "regret_per_decision.csv", per_decision.write_csv())

    _figures(
        plot_matrices(
            agree_panels,
            vmin=0.0,
            vmax=1.0,
            colorbar="share of decisions",
        ),
        tmp / "fig_agreement",
    )
    _figures(
        plot_matrices(
            [
                ("Kendall tau-b", compare.square(ranks, "kendall_tau", metrics), metrics, metrics),
                ("Spearman rho", compare.square(ranks, "spearman_rho", metrics), metrics, metrics),
            ],
            vmin=-1.0,
            vmax=1.0,
            cmap="coolwarm",
            colorbar="mean rank correlation over steps",
        ),
        tmp / "fig_rank_correlation",
    )
    row_names = [f"{r[0]}, run {display_name(r[1])}" for r in regret_text.rows]
    _figures(
        plot_matrices(
            [("relative regret of the run's choice", regret_matrix, row_names, metrics)],
            vmin=0.0,
            vmax=max(0.05, float(np.nanmax(regret_matrix))),
            cmap="magma",
            colorbar="mean relative regret",
            fmt=".2f",
        ),
        tmp / "fig_regret",
    )
    return [
        title,
        "",
        f"{n_dec} decisions of {n_runs} runs; per-decision choices in `comparison_choices.csv`.",
        "",
        "### Agreement matrix",
        "",
        agree_text.caption,
        "",
        agree_text.markdown(),
        "",
        *contested_lines,
        "![agreement](fig_agreement.png)",
        "",
        "### Rank correlations of viewpoint scores",
        "",
        tau_text.caption,
        "",
        tau_text.markdown(),
        "",
        rho_text.caption,
        "",
        rho_text.markdown(),
        "",
        "![rank correlations](fig_rank_correlation.png)",
        "",
        "### Regret of the run's choice under every metric",
        "",
        regret_text.caption,
        "",
        regret_text.markdown(),
        "",
        "![regret](fig_regret.png)",
        "",
    ]
