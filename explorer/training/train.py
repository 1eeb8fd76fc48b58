"""``explog train``: BCE on the central area, seeded flips and dropout, checkpoints, resume.

Randomness, all from ``SeedSequence(train.seed)``: child 0 initialises the weights, child 1
(with the epoch as spawn key) shuffles and flips each epoch, child 2 seeds the torch generator
of the dropout masks (its state is checkpointed). An interrupted run resumes from its last
checkpoint (every epoch, and every ``checkpoint_every_s`` inside one) to the same weights as
an uninterrupted run.

Files in the run directory: ``checkpoint.pt`` (model, optimiser, position, history; torch
format, internal only), ``best.safetensors`` (best validation loss so far), ``train.log``.
The final weights (best epoch) go to ``weights_out`` with provenance in their metadata.
"""

from __future__ import annotations

import math
import os
import platform
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from explorer.errors import InputError
from explorer.io import atomic_path
from explorer.prediction import crops
from explorer.prediction.configs import ExperimentConfig
from explorer.prediction.infer import resolve_device
from explorer.prediction.model import UNet, initialize
from explorer.prediction.weights import save_weights
from explorer.training.dataset import SplitData, load_split, read_manifest
from explorer.training.evaluate import Counts, confusion


@dataclass(frozen=True)
class TrainResult:
    weights_path: str
    epochs_done: int
    best_epoch: int
    best_val_loss: float
    train_time_s: float
    history: list[dict[str, Any]]


def _batch(
    data: SplitData,
    idx: np.ndarray,
    flips: np.ndarray | None,
    area: int,
    device: str,
    soft: tuple[np.ndarray, float] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Input (B, 4, S, S) and central-area target (B, A, A) of samples ``idx``.

    ``soft``: (teacher means (N, A, A) of the split, weight w): the target is
    ``w * teacher + (1 - w) * label`` (flipped with the sample; the area is centred)."""
    codes, target = data.codes[idx], data.target[idx]
    teacher = None if soft is None else soft[0][idx].astype(np.float32)
    if flips is not None:
        h, v = flips[:, 0], flips[:, 1]
        codes, target = codes.copy(), target.copy()
        codes[h], target[h] = codes[h][:, :, ::-1], target[h][:, :, ::-1]
        codes[v], target[v] = codes[v][:, ::-1], target[v][:, ::-1]
        if teacher is not None:
            teacher[h], teacher[v] = teacher[h][:, :, ::-1], teacher[v][:, ::-1]
            teacher = teacher.copy()
    x = torch.from_numpy(crops.codes_to_input(codes, area_size=area)).to(device)
    label = crops.area_of(target, area_size=area).astype(np.float32)
    if soft is not None and teacher is not None:
        label = soft[1] * teacher + (1.0 - soft[1]) * label
    t = torch.from_numpy(np.ascontiguousarray(label)).to(device)
    return x, t


def teacher_means(
    teacher_path: str | Path, data_dir: str | Path, split: str, *, cache: Path
) -> np.ndarray:
    """The teacher's prediction at dropout's expectation (one deterministic pass, every
    decoder block's masks at 1 - p: what its MC mean estimates) over the area of every sample
    of a split, float16 ``(N, A, A)``; cached in ``cache`` (keyed by the teacher's sha256 and
    the split's files), so that a resumed run reads the targets it started with."""
    import hashlib
    import json

    from explorer.paths import resolve_data_path
    from explorer.prediction.infer import Predictor, mc_predict_fast

    predictor = Predictor.load(resolve_data_path(teacher_path))
    manifest = read_manifest(data_dir)
    files = [p["sha256"] for p in manifest["plans"] if p["split"] == split]
    key = hashlib.sha256(
        json.dumps([predictor.weights_sha256, files, "expectation"]).encode()
    ).hexdigest()[:16]
    path = cache / f"teacher_{split}_{key}.npy"
    if path.is_file():
        return np.load(path)
    cfg = predictor.config
    data = load_split(data_dir, split, size=cfg.input_size)
    out = np.empty((data.size, cfg.area_size, cfg.area_size), np.float16)
    batch = 8
    for b0 in range(0, data.size, batch):
        codes = data.codes[b0 : b0 + batch]
        x = torch.from_numpy(crops.codes_to_input(codes, area_size=cfg.area_size))
        keeps = [torch.ones((1, codes.shape[0], c)) for c in cfg.decoder_widths]  # unread
        mean = mc_predict_fast(predictor.model, x, keeps, folded=predictor.folded, mc_blocks=0).mean
        out[b0 : b0 + batch] = mean.numpy().astype(np.float16)
    with atomic_path(path, make_parents=False) as tmp:
        with open(tmp, "wb") as fh:
            np.save(fh, out)
    return out


def _area_logits(model: UNet, x: torch.Tensor, keeps: list[torch.Tensor]) -> torch.Tensor:
    a0, a = model.config.area_start, model.config.area_size
    return model(x, keeps)[:, 0, a0 : a0 + a, a0 : a0 + a]


@torch.no_grad()
def validate(model: UNet, data: SplitData, *, device: str, batch_size: int = 64) -> dict[str, Any]:
    """Loss and scores of the deterministic pass (dropout replaced by its expectation)."""
    model.eval()
    area = model.config.area_size
    total, n = 0.0, 0
    unknown = Counts()
    for b0 in range(0, data.size, batch_size):
        idx = np.arange(b0, min(b0 + batch_size, data.size))
        x, t = _batch(data, idx, None, area, device)
        keeps = [
            torch.full((len(idx), c), 1.0 - model.config.dropout_p, device=device)
            for c in model.config.decoder_widths
        ]
        logits = _area_logits(model, x, keeps)
        total += float(F.binary_cross_entropy_with_logits(logits, t, reduction="sum"))
        n += t.numel()
        unk = crops.area_of(data.codes[idx], area_size=area) == crops.UNKNOWN
        unknown = unknown + confusion((logits > 0).cpu().numpy(), t.cpu().numpy() > 0.5, unk)
    s = unknown.scores()
    return {"val_loss": total / n, "val_f1_unknown": s["f1"], "val_iou_unknown": s["iou"]}


def _save_atomic(obj: Any, path: Path) -> None:
    with atomic_path(path, make_parents=False) as tmp:
        torch.save(obj, tmp)


class _Stop(Exception):
    """Raised by the SIGTERM handler so that the run checkpoints and stops."""


def train(
    config: ExperimentConfig,
    *,
    data_dir: str | Path,
    run_dir: str | Path,
    weights_out: str | Path,
    device: str = "auto",
    threads: int = 1,
    resume: bool = True,
    progress: bool = True,
    checkpoint_every_s: float = 300.0,
    max_steps: int | None = None,
    log: Callable[[str], None] | None = None,
) -> TrainResult | None:
    """Train (or resume) ``config``; returns None if stopped early (``max_steps``, SIGTERM)."""
    from explorer.progress import progress_bar

    torch.set_num_threads(threads)
    dev = resolve_device(device)
    run = Path(run_dir)
    run.mkdir(parents=True, exist_ok=True)
    log_file = open(run / "train.log", "a")  # noqa: SIM115 (closed in finally)

    def say(msg: str) -> None:
        line = f"{time.strftime('%Y-%m-%d %H:%M:%S')} {msg}"
        log_file.write(line + "\n")
        log_file.flush()
        if log is not None:
            log(line)

    tc, mc = config.train, config.model
    train_data = load_split(data_dir, "train", size=mc.input_size)
    val_data = load_split(data_dir, "val", size=mc.input_size)
    soft = None
    if tc.teacher:
        t0 = time.perf_counter()
        means = teacher_means(tc.teacher, data_dir, "train", cache=run)
        if means.shape != (train_data.size, mc.area_size, mc.area_size):
            raise InputError(f"teacher {tc.teacher}: area {means.shape[1:]} is not the model's")
        soft = (means, tc.teacher_weight)
        say(f"teacher means of {means.shape[0]} samples ({time.perf_counter() - t0:.0f} s)")
    seeds = np.random.SeedSequence(tc.seed).spawn(3)
    model = UNet(mc)
    initialize(model, torch.Generator().manual_seed(int(seeds[0].generate_state(1)[0])))
    model.to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    gen = torch.Generator().manual_seed(int(seeds[2].generate_state(1)[0]))
    steps_per_epoch = math.ceil(train_data.size / tc.batch_size)
    total_steps = steps_per_epoch * tc.epochs
    state: dict[str, Any] = {
        "epoch": 0,
        "batch": 0,
        "history": [],
        "train_time_s": 0.0,
        "best_val_loss": math.inf,
        "best_epoch": -1,
    }
    ckpt = run / "checkpoint.pt"
    if resume and ckpt.is_file():
        saved = torch.load(ckpt, map_location=dev, weights_only=True)
        if saved["config"] != config.to_dict():
            raise InputError(f"{ckpt} was written by another configuration: use a new --run-dir")
        model.load_state_dict(saved["model"])
        opt.load_state_dict(saved["optimizer"])
        gen.set_state(saved["dropout_rng"])
        state = saved["state"]
        say(f"resumed at epoch {state['epoch']} batch {state['batch']}")
    else:
        say(
            f"start {config.name}: {train_data.size} train / {val_data.size} val samples, "
            f"{steps_per_epoch} steps per epoch, device {dev}, {threads} thread(s)"
        )

    def checkpoint() -> None:
        _save_atomic(
            {
                "config": config.to_dict(),
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "dropout_rng": gen.get_state(),
                "state": state,
            },
            ckpt,
        )

    def on_term(signum: int, frame: Any) -> None:
        raise _Stop()

    old = signal.signal(signal.SIGTERM, on_term) if _main_thread() else None
    steps_run = 0
    last_loss = math.nan
    try:
        while state["epoch"] < tc.epochs:
            epoch = state["epoch"]
            rng = np.random.default_rng(np.random.SeedSequence(tc.seed, spawn_key=(1, epoch)))
            order = rng.permutation(train_data.size)
            flips = rng.random((train_data.size, 2)) < 0.5 if tc.flips else None
            model.train()
            bar = progress_bar(
                steps_per_epoch,
                initial=state["batch"],
                desc=f"epoch {epoch}",
                enabled=progress,
                unit="step",
            )
            t_mark = t_last = time.perf_counter()
            while state["batch"] < steps_per_epoch:
                k = state["batch"]
                idx = order[k * tc.batch_size : (k + 1) * tc.batch_size]
                step = epoch * steps_per_epoch + k
                if tc.lr_schedule == "cosine":
                    for g in opt.param_groups:
                        g["lr"] = 0.5 * tc.lr * (1 + math.cos(math.pi * step / total_steps))
                x, t = _batch(
                    train_data, idx, None if flips is None else flips[idx], mc.area_size, dev, soft
                )
                keeps = model.draw_keep_masks(gen, (len(idx),))
                loss = F.binary_cross_entropy_with_logits(_area_logits(model, x, keeps), t)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                last_loss = float(loss.detach())
                state["batch"] = k + 1
                steps_run += 1
                now = time.perf_counter()
                state["train_time_s"] += now - t_last
                t_last = now
                bar.update(1)
                bar.set_postfix(loss=f"{last_loss:.4f}")
                if now - t_mark > checkpoint_every_s:
                    checkpoint()
                    t_mark = now
                if max_steps is not None and steps_run >= max_steps:
                    checkpoint()
                    say(f"stopped after {steps_run} steps (max_steps), checkpointed")
                    return None
            bar.close()
            t0 = time.perf_counter()
            metrics = validate(model, val_data, device=dev)
            state["train_time_s"] += time.perf_counter() - t0
            row = {
                "epoch": epoch,
                "train_loss_last": last_loss,
                **metrics,
                "train_time_s": round(state["train_time_s"], 1),
            }
            state["history"].append(row)
            if metrics["val_loss"] < state["best_val_loss"]:
                state["best_val_loss"], state["best_epoch"] = metrics["val_loss"], epoch
                save_weights(run / "best.safetensors", model, info={"epoch": epoch})
            state["epoch"], state["batch"] = epoch + 1, 0
            checkpoint()
            say(
                " ".join(
                    f"{k}={v:.4f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
                )
            )
    except (_Stop, KeyboardInterrupt):
        checkpoint()
        say("interrupted; checkpointed, rerun the same command to resume")
        return None
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
        log_file.close()
    return _finish(
        config, state, run, Path(weights_out), data_dir, train_data, val_data, dev, threads
    )


def machine_name() -> str:
    """CPU model and core count (and the GPU when torch sees one)."""
    cpu = platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    out = f"{cpu} ({os.cpu_count()} cores)"
    if torch.cuda.is_available():
        out += f", {torch.cuda.get_device_name(0)}"
    return out


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _finish(
    config: ExperimentConfig,
    state: dict[str, Any],
    run: Path,
    weights_out: Path,
    data_dir: str | Path,
    train_data: SplitData,
    val_data: SplitData,
    device: str,
    threads: int,
) -> TrainResult:
    """Copy the best epoch's weights to ``weights_out`` with provenance in the metadata."""
    from explorer.prediction.weights import load_weights

    best = load_weights(run / "best.safetensors").model
    totals = read_manifest(data_dir)["totals"]
    info = {
        "config_name": config.name,
        "train": config.to_dict()["train"],
        "best_epoch": state["best_epoch"],
        "best_val_loss": state["best_val_loss"],
        "epochs": state["epoch"],
        "train_time_s": round(state["train_time_s"], 1),
        "dataset_totals": totals,
        "train_samples": train_data.size,
        "val_samples": val_data.size,
        "machine": f"{machine_name()}, device {device}, {threads} thread(s)",
        "torch": torch.__version__,
    }
    save_weights(weights_out, best, info=info)
    return TrainResult(
        weights_path=str(weights_out),
        epochs_done=state["epoch"],
        best_epoch=state["best_epoch"],
        best_val_loss=state["best_val_loss"],
        train_time_s=state["train_time_s"],
        history=state["history"],
    )
