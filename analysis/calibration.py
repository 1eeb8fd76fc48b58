"""Calibration of the MC-dropout prediction against the ground truth (issue 24, item 3).

Samples are the cells the prediction map uses: the unknown cells inside each frontier's
predicted area, in the map, at every decision step of a log (the log keeps exactly these,
:mod:`recorder.codec`), with the network's mean p, its MC variance v and the ground-truth label
y (1 occupied), the ground truth rebuilt from the plan the log carries. Cells where areas of
several frontiers overlap count once per area (each area is one prediction).

- reliability: :data:`BINS` equal-width bins of p; per bin the mean p, the frequency of y and
  the count; ECE = sum over bins of count/N * |freq - mean p|;
- Brier = mean (p - y)^2; NLL = mean -log(p^y (1-p)^(1-y)), p clamped to [1e-6, 1 - 1e-6];
- does the variance tell where the prediction is wrong: AUROC of v for the misclassified cells
  ((p > 0.5) != y), ties counting one half; and the error rate per variance decile.

The same figures for a dataset split (:func:`split_calibration`, ``explog evaluate-model
--calibration DIR``): the unknown cells of every sample's area, re-predicted at each n_s of
:data:`N_SAMPLES` with Table I's seeded masks.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

BINS = 10
P_CLAMP = 1e-6


@dataclass(frozen=True, eq=False)
class Samples:
    """Pooled cells: mean, variance, label."""

    mean: np.ndarray  # (N,) float64 in [0, 1]
    variance: np.ndarray  # (N,) float64 >= 0
    label: np.ndarray  # (N,) bool, ground truth occupied

    @staticmethod
    def concat(parts: list[Samples]) -> Samples:
        if not parts:
            return Samples(np.zeros(0), np.zeros(0), np.zeros(0, bool))
        return Samples(
            np.concatenate([p.mean for p in parts]),
            np.concatenate([p.variance for p in parts]),
            np.concatenate([p.label for p in parts]),
        )


def patch_samples(
    prediction: Any,  # explorer.records.PredictionSet (NaN where the log kept nothing)
    gt_occupied: np.ndarray,  # (H, W) bool
    observed: np.ndarray | None = None,  # (H, W) bool: unknown cells only, when given
) -> Samples:
    """The samples of one step's prediction (cells in the map, finite, unknown if given)."""
    h, w = gt_occupied.shape
    means, variances, labels = [], [], []
    for (i0, j0), mean, var in zip(
        prediction.offsets_ij, prediction.mean, prediction.variance, strict=True
    ):
        a_i, a_j = mean.shape
        ii, jj = np.meshgrid(np.arange(a_i) + int(i0), np.arange(a_j) + int(j0), indexing="ij")
        keep = (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w) & np.isfinite(mean)
        if observed is not None:
            keep &= ~observed[np.clip(ii, 0, h - 1), np.clip(jj, 0, w - 1)]
        means.append(np.asarray(mean, np.float64)[keep])
        variances.append(np.asarray(var, np.float64)[keep])
        labels.append(gt_occupied[ii[keep], jj[keep]])
    return Samples.concat(
        [Samples(m, v, y) for m, v, y in zip(means, variances, labels, strict=True)]
    )


def log_samples(log: Any) -> Samples:
    """Samples of every logged prediction of a log (InputError without a plan)."""
    from analysis.realised import truth_of

    gt = truth_of(log.start)
    return Samples.concat(
        [patch_samples(st.prediction, gt) for st in log.steps if st.prediction is not None]
    )


def auroc(score: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve of ``score`` for ``positive`` (ties one half); NaN if one
    class is empty."""
    from scipy.stats import rankdata

    n_pos = int(np.count_nonzero(positive))
    n_neg = len(positive) - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(score)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


@dataclass(frozen=True, eq=False)
class Calibration:
    """The figures of one set of samples."""

    n: int
    accuracy: float
    ece: float
    brier: float
    nll: float
    auroc_variance: float
    reliability: pl.DataFrame  # bin, lo, hi, count, mean_p, freq
    by_variance: pl.DataFrame  # decile, variance_lo, variance_hi, count, error_rate


def calibrate(s: Samples, *, bins: int = BINS) -> Calibration:
    p, v, y = s.mean, s.variance, s.label.astype(np.float64)
    n = len(p)
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    rel = []
    ece = 0.0
    for b in range(bins):
        m = which == b
        count = int(m.sum())
        mean_p = float(p[m].mean()) if count else float("nan")
        freq = float(y[m].mean()) if count else float("nan")
        if count:
            ece += count / n * abs(freq - mean_p)
        rel.append((b, float(edges[b]), float(edges[b + 1]), count, mean_p, freq))
    wrong = (p > 0.5) != s.label
    pc = np.clip(p, P_CLAMP, 1 - P_CLAMP)
    deciles = []
    if n:
        qs = np.quantile(v, np.linspace(0, 1, 11))
        dec = np.clip(np.searchsorted(qs[1:-1], v, side="right"), 0, 9)
        for d in range(10):
            m = dec == d
            count = int(m.sum())
            deciles.append(
                (
                    d,
                    float(qs[d]),
                    float(qs[d + 1]),
                    count,
                    float(wrong[m].mean()) if count else float("nan"),
                )
            )
    return Calibration(
        n=n,
        accuracy=float(1 - wrong.mean()) if n else float("nan"),
        ece=float(ece) if n else float("nan"),
        brier=float(np.mean((p - y) ** 2)) if n else float("nan"),
        nll=float(-np.mean(y * np.log(pc) + (1 - y) * np.log(1 - pc))) if n else float("nan"),
        auroc_variance=auroc(v, wrong) if n else float("nan"),
        reliability=pl.DataFrame(
            rel, schema=["bin", "lo", "hi", "count", "mean_p", "freq"], orient="row"
        ),
        by_variance=pl.DataFrame(
            deciles,
            schema=["decile", "variance_lo", "variance_hi", "count", "error_rate"],
            orient="row",
        ),
    )


def load_report(out: Path) -> dict[str, Calibration]:
    """The results a :func:`write_report` folder holds (its two CSVs), to plot them again."""
    rows = pl.read_csv(out / "calibration.csv")
    bins = pl.read_csv(out / "calibration_bins.csv")
    results = {}
    for r in rows.iter_rows(named=True):
        mine = bins.filter(pl.col("set") == r["set"])
        rel = mine.filter(pl.col("kind") == "reliability")
        dec = mine.filter(pl.col("kind") == "variance_decile")
        results[r["set"]] = Calibration(
            n=int(r["cells"]),
            accuracy=float(r["accuracy"]),
            ece=float(r["ece"]),
            brier=float(r["brier"]),
            nll=float(r["nll"]),
            auroc_variance=float(r["auroc_variance"]),
            reliability=rel.select(
                pl.col("index").alias("bin"), "lo", "hi", "count", "mean_p", "freq"
            ),
            by_variance=dec.select(
                pl.col("index").alias("decile"),
                pl.col("lo").alias("variance_lo"),
                pl.col("hi").alias("variance_hi"),
                "count",
                "error_rate",
            ),
        )
    return results


def replot(out: Path) -> None:
    """Draw a report folder's calibration.{png,svg,pdf} again from its CSVs."""
    from analysis.figures import save_figure

    fig = plot_calibration(load_report(out))
    for suffix in (".png", ".svg", ".pdf"):
        save_figure(fig, out / f"calibration{suffix}", overwrite=True)


def summary_row(name: str, c: Calibration) -> dict[str, Any]:
    return {
        "set": name,
        "cells": c.n,
        "accuracy": c.accuracy,
        "ece": c.ece,
        "brier": c.brier,
        "nll": c.nll,
        "auroc_variance": c.auroc_variance,
    }


def summary_csv(rows: list[dict[str, Any]]) -> str:
    """:func:`summary_row` rows as CSV text."""
    return pl.DataFrame(rows).write_csv()


def plot_calibration(results: dict[str, Calibration]) -> Any:
    """Reliability diagram (left) and error rate per variance decile (right), one line per
    set of samples (e.g. per n_s)."""
    from analysis.figures import COLUMN_WIDTH_IN, pyplot

    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(2 * COLUMN_WIDTH_IN, 2.4), constrained_layout=True)
    a.plot([0, 1], [0, 1], color="0.6", lw=0.7, ls=":")
    for name, c in results.items():
        r = c.reliability.filter(pl.col("count") > 0)
        a.plot(
            r["mean_p"], r["freq"], marker="o", ms=2.5, lw=1.0, label=f"{name} (ECE {c.ece:.3f})"
        )
        d = c.by_variance.filter(pl.col("count") > 0)
        if d.height > 1:  # a set without variance (n_s = 1) has no deciles to draw
            b.plot(d["decile"] + 1, d["error_rate"], marker="o", ms=2.5, lw=1.0, label=name)
        else:
            b.plot([], [], marker="o", ms=2.5, lw=1.0, label=f"{name}: no variance")
    a.set_xlabel("predicted occupancy (MC mean)")
    a.set_ylabel("observed frequency (ground truth)")
    a.set_title("reliability")
    a.legend(loc="upper left")
    b.set_xlabel("MC-variance decile")
    b.set_ylabel("error rate (p > 0.5 wrong)")
    b.set_title("is the variance high where the mean is wrong?")
    b.legend(loc="upper left")
    for ax in (a, b):
        ax.grid(alpha=0.3, lw=0.5)
    return fig


N_SAMPLES = (1, 2, 5, 10, 20)
"""The MC-dropout pass counts n_s the calibration is reported at (issue 24)."""


def split_samples(
    predictor: Any,  # explorer.prediction.infer.Predictor
    data_dir: str | Path,
    *,
    split: str = "test",
    n_samples: tuple[int, ...] = N_SAMPLES,
    seed: int = 0,
    limit: int | None = None,
    progress: Any = None,  # callable(samples done) or None
) -> dict[int, Samples]:
    """Samples of a dataset split (the unknown cells of every sample's 80 x 80 area, as Table
    I's 'unknown cells') at each n_s, from :func:`explorer.training.evaluate.mc_split_batches`
    (the n_s = 10 mean is Table I's)."""
    from explorer.training.evaluate import mc_split_batches

    parts: dict[int, list[Samples]] = {n: [] for n in n_samples}
    for batch in mc_split_batches(
        predictor, data_dir, split=split, n_samples=tuple(n_samples), seed=seed, limit=limit
    ):
        keep = batch.unknown
        for n in n_samples:
            parts[n].append(
                Samples(
                    np.asarray(batch.mean[n][keep], np.float64),
                    np.asarray(batch.variance[n][keep], np.float64),
                    batch.target[keep],
                )
            )
        if progress is not None:
            progress(batch.first + len(batch.target))
    return {n: Samples.concat(p) for n, p in parts.items()}


def split_calibration(
    predictor: Any,
    data_dir: str | Path,
    *,
    split: str = "test",
    n_samples: tuple[int, ...] = N_SAMPLES,
    seed: int = 0,
    limit: int | None = None,
    progress: Any = None,
) -> dict[str, Calibration]:
    """``{"n_s=N": Calibration}`` of a dataset split for each n_s (:func:`split_samples`)."""
    got = split_samples(
        predictor,
        data_dir,
        split=split,
        n_samples=n_samples,
        seed=seed,
        limit=limit,
        progress=progress,
    )
    return {f"n_s={n}": calibrate(s) for n, s in got.items()}


def bins_csv(results: dict[str, Calibration]) -> str:
    """Every set's reliability bins and variance deciles as one long CSV (kind, set, ...)."""
    frames = []
    for name, c in results.items():
        r = c.reliability.select(
            pl.lit("reliability").alias("kind"),
            pl.lit(name).alias("set"),
            pl.col("bin").alias("index"),
            pl.col("lo"),
            pl.col("hi"),
            pl.col("count"),
            pl.col("mean_p"),
            pl.col("freq"),
            pl.lit(None, pl.Float64).alias("error_rate"),
        )
        d = c.by_variance.select(
            pl.lit("variance_decile").alias("kind"),
            pl.lit(name).alias("set"),
            pl.col("decile").alias("index"),
            pl.col("variance_lo").alias("lo"),
            pl.col("variance_hi").alias("hi"),
            pl.col("count"),
            pl.lit(None, pl.Float64).alias("mean_p"),
            pl.lit(None, pl.Float64).alias("freq"),
            pl.col("error_rate"),
        )
        frames += [r, d]
    return pl.concat(frames, how="vertical_relaxed").write_csv(float_precision=6)


def write_report(
    results: dict[str, Calibration], out: Path, *, title: str, intro: list[str]
) -> list[dict[str, Any]]:
    """OUT/calibration.md (``title``, ``intro`` lines, the table, the figure), calibration.csv
    (the table), calibration_bins.csv (:func:`bins_csv`) and calibration.{png,svg,pdf}
    (:func:`plot_calibration`), each written atomically; returns the table's rows."""
    from analysis.figures import save_figure
    from analysis.tables import write_atomic

    rows = [summary_row(name, c) for name, c in results.items()]
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "calibration.csv", summary_csv(rows))
    write_atomic(out / "calibration_bins.csv", bins_csv(results))
    fig = plot_calibration(results)
    for suffix in (".png", ".svg", ".pdf"):
        save_figure(fig, out / f"calibration{suffix}", overwrite=True)
    lines = [f"# {title}", "", *intro, "", markdown_table(rows), ""]
    lines += ["![calibration](calibration.png)", ""]
    write_atomic(out / "calibration.md", "\n".join(lines))
    return rows


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """:func:`summary_row` rows as a markdown table."""
    lines = [
        "| set | cells | accuracy | ECE | Brier | NLL | AUROC(variance, wrong) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['set']} | {r['cells']} | {r['accuracy']:.4f} | {r['ece']:.4f} | "
            f"{r['brier']:.4f} | {r['nll']:.4f} | {r['auroc_variance']:.4f} |"
        )
    return "\n".join(lines)


def format_row(r: dict[str, Any]) -> str:
    """One :func:`summary_row` as the line the commands print."""
    return (
        f"{r['set']:<8} cells {r['cells']:>9}  acc {r['accuracy']:.4f}  ECE {r['ece']:.4f}  "
        f"Brier {r['brier']:.4f}  NLL {r['nll']:.4f}  AUROC(var) {r['auroc_variance']:.4f}"
    )


def split_report(
    predictor: Any,  # explorer.prediction.infer.Predictor
    data_dir: str | Path,
    out: Path,
    *,
    split: str = "test",
    n_samples: tuple[int, ...] = N_SAMPLES,
    seed: int = 0,
    limit: int | None = None,
    progress: Any = None,  # callable(samples done) or None
) -> list[dict[str, Any]]:
    """:func:`split_calibration` of a dataset split written as :func:`write_report` into
    ``out``; returns the table's rows."""
    from explorer.training.dataset import read_manifest

    totals = read_manifest(data_dir)["totals"]
    total = int(totals.get(split, 0))
    size = total if limit is None else min(-(-int(limit) // 8) * 8, total)  # whole batches
    results = split_calibration(
        predictor,
        data_dir,
        split=split,
        n_samples=n_samples,
        seed=seed,
        limit=limit,
        progress=progress,
    )
    sha = getattr(predictor, "weights_sha256", "") or "-"
    subset = "" if size == total else f" (the first {size} of {total})"
    intro = [
        f"Dataset `{data_dir}`, split `{split}`, {size} samples{subset}; weights sha256 "
        f"`{sha[:16]}`; dropout seed {seed}.",
        "",
        "Cells: the cells of every sample's 80 x 80 predicted area that are unknown in the "
        "input (Table I's 'unknown cells'), with the MC mean p and variance v at each n_s "
        "against the ground truth (analysis.calibration). Each n_s uses the masks "
        "`explog evaluate-model` draws at that n_s (same seed), so n_s = 10 is Table I's "
        "prediction. ECE over 10 equal-width bins of p; AUROC of v for the cells that "
        "p > 0.5 misclassifies (0.5: the variance does not tell; n_s = 1 has none).",
    ]
    return write_report(
        results, out, title=f"Calibration of the MC-dropout prediction: {split} split", intro=intro
    )
