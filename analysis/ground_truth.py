"""The report's "Ground truth" section (issue 24): oracle rows, realised-information agreement
per metric, calibration of the logged predictions, observable coverage.

Each part is written when its inputs are there: variant rows (``PI_m (oracle)``) when runs with
``prediction.source = ground_truth`` are counted; agreement when counted runs were made with
``--score-all``; calibration when counted runs logged a network prediction. Logs without a
plan (an older schema) are skipped with a warning.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import polars as pl

from analysis.tables import TextTable, fmt, write_atomic, write_table
from analysis.variants import split_label


def agreement_text(table: pl.DataFrame, *, n_steps: int, n_logs: int) -> TextTable:
    rows = [
        [
            r["metric"],
            r["band"],
            str(r["steps"]),
            fmt(r["tau_cells"], ".3f"),
            fmt(r["rho_cells"], ".3f"),
            fmt(r["tau_fsmi"], ".3f"),
            fmt(r["rho_fsmi"], ".3f"),
            fmt(r["top1_rate"], ".3f"),
            fmt(r["regret_cells_mean"], ".1f"),
        ]
        for r in table.iter_rows(named=True)
    ]
    return TextTable(
        header=[
            "metric",
            "coverage",
            "steps",
            "tau (cells)",
            "rho (cells)",
            "tau (FSMI)",
            "rho (FSMI)",
            "top-1",
            "regret (cells)",
        ],
        rows=rows,
        caption=f"Each metric's viewpoint values against the information the viewpoints really "
        f"give (noise-free scan on the ground truth at the metric's own yaw; analysis.realised), "
        f"over {n_steps} decision steps of {n_logs} --score-all runs with at least two "
        "viewpoints: Kendall tau-b and Spearman rho within a step against new cells and "
        "realised FSMI (means over the steps where both vary; I_n never varies); top-1: share "
        "of steps where the metric's best viewpoint gains as many new cells as the step's best "
        "(position, yaw); regret: mean cells short of that best.",
    )


def section(
    counted: pl.DataFrame,
    tmp: Path,
    *,
    cache_dir: Path | None = None,
    on_warning: Callable[[str], None] | None = None,
    steps_csv: bool = False,
) -> list[str]:
    """Markdown lines of the section; its tables and figures are written into ``tmp``, and
    with ``steps_csv`` also ``realised_steps.csv``, the agreement of every (log, step, metric)
    (megabytes for a study: only where the caller asks for it)."""
    from analysis.agreement import agreement_steps, agreement_table, load_realised

    lines = ["## Ground truth", ""]
    variants = sorted({m for m in counted["method"] if split_label(m)[1]})
    if variants:
        lines += [
            "Variant rows in Table II and the paired statistics: "
            + ", ".join(variants)
            + " (`PI_m (oracle)`: `prediction.source = ground_truth`, the perfect predictor: "
            "ground truth inside each frontier's predicted area, variance 0).",
            "",
        ]
    if "coverage_observable" in counted.columns:
        obs = counted["coverage_observable"].drop_nulls().cast(pl.Float64).to_numpy()
        cov = counted["coverage"].cast(pl.Float64).to_numpy()
        if len(obs):
            lines += [
                f"Observable coverage (observed over observable free cells, analysis.observable)"
                f": min {float(obs.min()):.4f}, mean {float(obs.mean()):.4f} over {len(obs)} runs "
                f"(coverage: min {float(cov.min()):.4f}).",
                "",
            ]
    score_all = [Path(p) for p in counted.filter(pl.col("score_all"))["log"]]
    if score_all:
        realised = load_realised(score_all, cache_dir=cache_dir, on_warning=on_warning)
        steps = agreement_steps(realised)
        if not steps.is_empty():
            table = agreement_table(steps)
            text = agreement_text(
                table, n_steps=steps.select("log", "step").unique().height, n_logs=len(score_all)
            )
            write_table(text, table, tmp / "realised_agreement")
            if steps_csv:
                write_atomic(tmp / "realised_steps.csv", steps.write_csv())
            lines += ["### Realised information per metric", "", text.caption, ""]
            lines += [text.markdown(), ""]
    else:
        lines += ["Realised information: not computed (no counted --score-all run).", ""]
    lines += _calibration(counted, tmp)
    return lines


def _calibration(counted: pl.DataFrame, tmp: Path) -> list[str]:
    from analysis.calibration import Samples, calibrate, log_samples, plot_calibration, summary_row
    from analysis.figures import save_figure
    from explorer.errors import InputError
    from recorder import read_log

    parts = []
    # The paper's method's own runs (each log is read once more; the other methods' --score-all
    # predictions are the same network on other maps and add time, not a different question).
    network = counted.filter((pl.col("weights") != "") & (pl.col("method") == "PI_m"))
    for path in network["log"]:
        try:
            parts.append(log_samples(read_log(path)))
        except InputError:
            continue
    samples = Samples.concat(parts)
    if len(samples.mean) == 0:
        return ["Calibration: not computed (no counted run logged a network prediction).", ""]
    c = calibrate(samples)
    row = summary_row("logged", c)
    write_atomic(tmp / "calibration.csv", pl.DataFrame([row]).write_csv())
    fig = plot_calibration({"logged n_s": c})
    for suffix in (".png", ".svg", ".pdf"):
        save_figure(fig, tmp / f"calibration{suffix}")
    return [
        "### Calibration of the logged predictions",
        "",
        f"{c.n} cells (the unknown cells of every predicted area at every step) of the "
        f"{len(parts)} counted network PI_m runs: accuracy {c.accuracy:.4f}, "
        f"ECE {c.ece:.4f}, Brier {c.brier:.4f}, "
        f"NLL {c.nll:.4f}, AUROC of the variance for misclassified cells "
        f"{c.auroc_variance:.4f} (analysis.calibration; other n_s: explog calibration "
        "--n-samples).",
        "",
        "![calibration](calibration.png)",
        "",
    ]
