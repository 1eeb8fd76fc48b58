"""The model card (``datasets/models/MODEL_CARD.md``), written from measured figures only.

``explog evaluate-model --card PATH`` writes it: the configuration and provenance come from
the weights file's metadata, Table I and the latency from the evaluation just run, the
fast/naive ratio from :func:`explorer.training.latency.inference_benchmark`, and the
sha256 from the file's bytes.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from explorer.io import atomic_write, sha256_file
from explorer.prediction.configs import CPU_DEVIATIONS, PRESETS
from explorer.training.evaluate import TableI
from explorer.training.latency import InferenceBench


def sha256_of(path: str | Path) -> str:
    return sha256_file(path)


def model_card(
    weights_path: str | Path,
    *,
    info: dict[str, Any],
    model_config: dict[str, Any],
    table: TableI,
    bench: InferenceBench,
    data_dir: str | Path,
    dataset_config: dict[str, Any],
    split: str,
) -> str:
    """The card's markdown text."""
    name = info.get("config_name", "?")
    hours = float(info.get("train_time_s", float("nan"))) / 3600.0
    totals = info.get("dataset_totals", {})
    deviations = CPU_DEVIATIONS if name == "cpu" else ()
    paper = PRESETS["paper"]
    lines = [
        f"# Model card: `{Path(weights_path).name}`",
        "",
        "Occupancy-map prediction network (paper section III-A, docs/method.md section 6): a U-Net",
        "with a ResNet-18 encoder (first convolution taking 4 channels: free, occupied, unknown,",
        "predicted-area mask) and a decoder of five convolution blocks, each followed by MC",
        "dropout (p = 0.2, whole channels, kept on at inference). It predicts the occupancy of the",
        "central 80 x 80 cells (8 m x 8 m at 0.1 m) around a frontier centroid; n_s = 10",
        "stochastic passes give the mean and the (population) variance.",
        "",
        f"sha256 `{sha256_of(weights_path)}` ({os.path.getsize(weights_path)} bytes, "
        "safetensors, float32; the architecture is in the file's metadata).",
        "",
        f"## Configuration `{name}`",
        "",
        f"- model: `{json.dumps(model_config)}`",
        f"- train: `{json.dumps(info.get('train'))}`",
        "",
        "Deviations from the paper's configuration "
        f"(`paper`: {paper.model.input_size} x {paper.model.input_size} input, widths "
        f"{'/'.join(map(str, paper.model.encoder_widths))}, batch {paper.train.batch_size}, "
        f"{paper.train.epochs} epochs):",
        "",
        *[f"- {d}" for d in deviations],
        *([] if deviations else ["- none"]),
        "",
        "## Data",
        "",
        f"Crops taken at every frontier centroid of every decision step while exploring "
        f"generated plans with I_n (nearest frontier), at most "
        f"{dataset_config.get('samples_per_plan')} per plan (uniformly sampled), split by plan. "
        f"Plan seeds {dataset_config.get('first_seed')} onwards "
        "(the evaluation environments use seeds 1001-1004).",
        "",
        "| split | plans | samples | paper |",
        "|---|---|---|---|",
        f"| train | {dataset_config.get('train_plans')} | {totals.get('train')} | 17,653 |",
        f"| val | {dataset_config.get('val_plans')} | {totals.get('val')} | 1,765 |",
        f"| test | {dataset_config.get('test_plans')} | {totals.get('test')} | 1,000 |",
        "",
        "## Training",
        "",
        f"- {info.get('epochs')} epochs, best validation loss {info.get('best_val_loss'):.4f} at "
        f"epoch {info.get('best_epoch')} (these weights)",
        f"- training time {hours:.2f} h on {info.get('machine')} (torch {info.get('torch')}), "
        "measured by `explog train`, validation included",
        "",
        f"## Table I (test split of `{data_dir}`, {table.n_samples} samples, split `{split}`)",
        "",
        "Occupied class, predicted occupied where the MC mean > 0.5; counts pooled over all",
        f"samples. 'unknown cells': the {table.n_unknown_cells} area cells unknown in the input",
        "(the cells the prediction map replaces); 'all cells': every cell of the 80 x 80 area.",
        "",
        table.format(),
        "",
        "Not like for like: the paper's ground truth comes from Gazebo worlds of HouseExpo plans",
        "and its latency from an RTX 3090; here everything outside a plan's polygon is occupied",
        "(docs/method.md section 2), which makes large solid occupied regions part of the task.",
        "",
        "## Inference latency (this CPU)",
        "",
        *[f"    {line}" for line in bench.lines()],
        "",
        "## Regenerate",
        "",
        "See `datasets/README.md`, section models.",
        "",
    ]
    return "\n".join(lines)


KEPT_SECTION = "## Calibration"
"""The card's one hand-written section (copied in from ``evaluate-model --calibration``
reports): a rewrite of the card keeps it, before the latency section."""
_BEFORE = "## Inference latency"


def write_model_card(path: str | Path, text: str) -> None:
    """Write the card ``text``, keeping the :data:`KEPT_SECTION` of the card already there."""
    old = Path(path).read_text() if Path(path).is_file() else ""
    if KEPT_SECTION in old and KEPT_SECTION not in text and _BEFORE in text:
        start = old.index(KEPT_SECTION)
        end = old.find("\n## ", start + len(KEPT_SECTION))
        kept = old[start : end + 1 if end >= 0 else len(old)].rstrip("\n") + "\n\n"
        text = text.replace(_BEFORE, kept + _BEFORE, 1)
    atomic_write(path, text, make_parents=False)


def table_json(table: TableI, bench: InferenceBench) -> dict[str, Any]:
    return {"table_i": dataclasses.asdict(table), "bench": dataclasses.asdict(bench)}
