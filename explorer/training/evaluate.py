"""Table I: segmentation scores of the occupied class over the predicted area, and latency.

A cell is predicted occupied when the MC mean (n_s passes) exceeds 0.5. Scores are computed
from counts pooled over all samples (not averaged per sample), over two cell sets of each
80 x 80 area: the cells unknown in the input (the cells the prediction map replaces), and all
cells of the area (the paper's likely convention).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

PAPER_TABLE_I = {
    "accuracy": 0.980,
    "precision": 0.815,
    "recall": 0.554,
    "f1": 0.636,
    "iou": 0.518,
    "latency_ms": 25.7,
}
"""The paper's Table I (latency: n_s = 10 passes on an NVIDIA RTX 3090)."""

SCORES = ("accuracy", "precision", "recall", "f1", "iou")


@dataclass(frozen=True)
class Counts:
    """Confusion counts of the occupied class."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0

    def __add__(self, other: Counts) -> Counts:
        return Counts(
            self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn
        )

    def scores(self) -> dict[str, float]:
        def ratio(a: int, b: int) -> float:
            return a / b if b else float("nan")

        total = self.tp + self.fp + self.fn + self.tn
        return {
            "accuracy": ratio(self.tp + self.tn, total),
            "precision": ratio(self.tp, self.tp + self.fp),
            "recall": ratio(self.tp, self.tp + self.fn),
            "f1": ratio(2 * self.tp, 2 * self.tp + self.fp + self.fn),
            "iou": ratio(self.tp, self.tp + self.fp + self.fn),
        }


def confusion(pred: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None) -> Counts:
    """Counts over cells where ``mask`` (default: all); arrays of one shape, bool."""
    p = np.asarray(pred, bool)
    t = np.asarray(target, bool)
    m = np.ones_like(p) if mask is None else np.asarray(mask, bool)
    return Counts(
        tp=int((p & t & m).sum()),
        fp=int((p & ~t & m).sum()),
        fn=int((~p & t & m).sum()),
        tn=int((~p & ~t & m).sum()),
    )


@dataclass(frozen=True)
class TableI:
    """Scores over unknown cells and over all cells, and the inference latency."""

    unknown: dict[str, float]
    all_cells: dict[str, float]
    n_samples: int
    n_unknown_cells: int
    latency_one_ms: float | None = None
    latency_batch8_ms: float | None = None

    def format(self) -> str:
        """Markdown table with the paper's row first."""
        head = "| | Accuracy | Precision | Recall | F1 | IoU | Latency (ms) |"
        rows = [head, "|---|---|---|---|---|---|---|"]
        paper = " | ".join(f"{PAPER_TABLE_I[k]:.3f}" for k in SCORES)
        rows.append(f"| paper (its data, RTX 3090) | {paper} | {PAPER_TABLE_I['latency_ms']} |")
        lat = "" if self.latency_one_ms is None else f"{self.latency_one_ms:.1f}"
        if self.latency_batch8_ms is not None:
            lat += f" (8 frontiers: {self.latency_batch8_ms:.1f})"
        for name, s in (("ours, unknown cells", self.unknown), ("ours, all cells", self.all_cells)):
            vals = " | ".join(f"{s[k]:.3f}" for k in SCORES)
            rows.append(f"| {name} | {vals} | {lat} |")
        return "\n".join(rows)


def format_tables(named: list[tuple[str, TableI]]) -> str:
    """Markdown Table I of several models on one split: the paper's row, then each model's
    row over the unknown cells, then over all cells, and the F1 of each against the first."""
    head = "| | Accuracy | Precision | Recall | F1 | IoU | Latency (ms) |"
    rows = [head, "|---|---|---|---|---|---|---|"]
    paper = " | ".join(f"{PAPER_TABLE_I[k]:.3f}" for k in SCORES)
    rows.append(f"| paper (its data, RTX 3090) | {paper} | {PAPER_TABLE_I['latency_ms']} |")
    for cells, attr in (("unknown cells", "unknown"), ("all cells", "all_cells")):
        for name, table in named:
            s = getattr(table, attr)
            lat = "" if table.latency_one_ms is None else f"{table.latency_one_ms:.1f}"
            if table.latency_batch8_ms is not None:
                lat += f" (8 frontiers: {table.latency_batch8_ms:.1f})"
            vals = " | ".join(f"{s[k]:.3f}" for k in SCORES)
            rows.append(f"| {name}, {cells} | {vals} | {lat} |")
    if len(named) > 1:
        base_name, base = named[0]
        for name, table in named[1:]:
            d_unk = table.unknown["f1"] - base.unknown["f1"]
            d_all = table.all_cells["f1"] - base.all_cells["f1"]
            ok = "met" if min(d_unk, d_all) >= -0.02 else "NOT met"
            rows.append(
                f"\nF1 {name} - {base_name}: {d_unk:+.3f} (unknown cells), {d_all:+.3f} "
                f"(all cells); target within 0.02: {ok}"
            )
    return "\n".join(rows)


def evaluate_model(
    weights_path: str | Path,
    data_dir: str | Path,
    *,
    split: str = "test",
    n_samples: int = 10,
    seed: int = 0,
    batch_frontiers: int = 8,
    device: str = "cpu",
    progress: bool = True,
    with_latency: bool = True,
    mc_blocks: int | None = None,
) -> TableI:
    """Score a weights file on a dataset split with MC inference (fast path), seeded.

    ``mc_blocks``: MC dropout in the last this many decoder blocks only (a prediction
    model's setting, explorer.config.PREDICTION_MODELS); None: all of them."""
    import torch

    from explorer.prediction import crops
    from explorer.prediction.infer import Predictor, dropout_generator, mc_predict_fast
    from explorer.progress import progress_bar
    from explorer.training.dataset import load_split

    predictor = Predictor.load(weights_path, device=device, mc_blocks=mc_blocks)
    cfg = predictor.config
    data = load_split(data_dir, split, size=cfg.input_size)
    unknown = all_cells = Counts()
    n_unknown = 0
    starts = range(0, data.size, batch_frontiers)
    bar = progress_bar(len(starts), desc=split, unit="batch", enabled=progress)
    for b0 in starts:
        bar.update(1)
        codes = data.codes[b0 : b0 + batch_frontiers]
        x = torch.from_numpy(crops.codes_to_input(codes, area_size=cfg.area_size))
        keeps = predictor.model.draw_keep_masks(
            dropout_generator(seed, b0 // batch_frontiers), (n_samples, codes.shape[0])
        )
        x = x.to(predictor.device)
        result = mc_predict_fast(
            predictor.model, x, keeps, folded=predictor.folded, mc_blocks=mc_blocks
        )
        mean = result.mean.cpu().numpy()
        pred = mean > 0.5
        target = crops.area_of(data.target[b0 : b0 + batch_frontiers], area_size=cfg.area_size)
        unk = crops.area_of(codes, area_size=cfg.area_size) == crops.UNKNOWN
        unknown = unknown + confusion(pred, target > 0, unk)
        all_cells = all_cells + confusion(pred, target > 0)
        n_unknown += int(unk.sum())
    bar.close()
    lat1 = lat8 = None
    if with_latency:
        from explorer.training.latency import inference_benchmark

        bench = inference_benchmark(predictor=predictor, n_samples=n_samples, with_naive=False)
        lat1, lat8 = bench.fast_one_ms, bench.fast_batch_ms
    return TableI(
        unknown=unknown.scores(),
        all_cells=all_cells.scores(),
        n_samples=data.size,
        n_unknown_cells=n_unknown,
        latency_one_ms=lat1,
        latency_batch8_ms=lat8,
    )


@dataclass(frozen=True, eq=False)
class McBatch:
    """One batch of a split's samples with its MC moments at several n_s (calibration)."""

    first: int  # index of the batch's first sample in the split
    target: np.ndarray  # (B, A, A) bool, ground truth occupied over the area
    unknown: np.ndarray  # (B, A, A) bool, cells unknown in the input
    mean: dict[int, np.ndarray]  # n_s -> (B, A, A) float32 MC mean
    variance: dict[int, np.ndarray]  # n_s -> (B, A, A) float32 MC (population) variance


def mc_split_batches(
    predictor: Any,  # explorer.prediction.infer.Predictor
    data_dir: str | Path,
    *,
    split: str = "test",
    n_samples: tuple[int, ...] = (10,),
    seed: int = 0,
    batch_frontiers: int = 8,
    limit: int | None = None,
) -> Iterator[McBatch]:
    """The split's samples in :func:`evaluate_model`'s batches with the MC mean and variance
    at every n_s of ``n_samples``: the encoder runs once per batch, the decoder n_s times with
    the masks :func:`evaluate_model` draws at that n_s (same seed, same batch index), so the
    n_s = 10 mean is Table I's bit for bit. ``limit``: the first ``limit`` samples, rounded up
    to whole batches, so that they are predicted exactly as in the whole split."""
    import torch

    from explorer.prediction import crops
    from explorer.prediction.fast import decode_fast, encode_fast
    from explorer.prediction.infer import _moments, dropout_generator
    from explorer.training.dataset import load_split

    cfg = predictor.config
    data = load_split(data_dir, split, size=cfg.input_size)
    size = data.size
    if limit is not None:
        size = min(-(-int(limit) // batch_frontiers) * batch_frontiers, data.size)
    with torch.no_grad():
        for b0 in range(0, size, batch_frontiers):
            codes = data.codes[b0 : min(b0 + batch_frontiers, size)]
            x = torch.from_numpy(crops.codes_to_input(codes, area_size=cfg.area_size))
            feats = encode_fast(predictor.model, x.to(predictor.device))
            means, variances = {}, {}
            for n in n_samples:
                keeps = predictor.model.draw_keep_masks(
                    dropout_generator(seed, b0 // batch_frontiers), (n, codes.shape[0])
                )
                probs = decode_fast(predictor.model, feats, keeps, folded=predictor.folded)
                moments = _moments(probs)
                means[n] = moments.mean.cpu().numpy()
                variances[n] = moments.variance.cpu().numpy()
            target = crops.area_of(data.target[b0 : b0 + len(codes)], area_size=cfg.area_size)
            yield McBatch(
                first=b0,
                target=target > 0,
                unknown=crops.area_of(codes, area_size=cfg.area_size) == crops.UNKNOWN,
                mean=means,
                variance=variances,
            )
