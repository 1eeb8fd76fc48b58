"""Inference timing for ``explog bench`` and the model card: fast MC path vs the naive one.

Times :meth:`Predictor.predict` end to end (crops, encoder, n_s decoder passes, moments) on a
synthetic map, for one frontier and for a batch of frontiers, with the fast path and with the
naive path (n_s full forward passes). Each figure is the best of ``repeats`` runs after one
warm-up, in the calling process's torch thread setting.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from explorer.paths import SHIPPED_WEIGHTS, shipped
from explorer.prediction.fast import encode_fast
from explorer.prediction.infer import Predictor


@dataclass(frozen=True)
class InferenceBench:
    """Wall-clock milliseconds per ``predict`` call (best of repeats)."""

    model: str  # weights file, or "random cpu-config weights"
    device: str
    threads: int
    n_samples: int
    n_frontiers: int
    fast_one_ms: float
    fast_batch_ms: float
    naive_batch_ms: float | None
    naive_one_ms: float | None
    encoder_plain_ms: float | None = None
    """``model.encoder`` on the batch's crops (its max pool is ``max_pool2d``)."""
    encoder_fast_ms: float | None = None
    """:func:`encode_fast` on the same crops (the same bits, a separable max pool)."""

    @property
    def ratio(self) -> float | None:
        """naive / fast time for the batch."""
        return None if self.naive_batch_ms is None else self.naive_batch_ms / self.fast_batch_ms

    def lines(self) -> list[str]:
        out = [
            f"map prediction ({self.model}, {self.device}, {self.threads} thread(s), "
            f"n_s = {self.n_samples}, best of repeats)",
            f"  fast path, 1 frontier:   {self.fast_one_ms:8.1f} ms",
            f"  fast path, {self.n_frontiers} frontiers:  {self.fast_batch_ms:8.1f} ms",
        ]
        if self.encoder_plain_ms is not None and self.encoder_fast_ms is not None:
            out += [
                f"  encoder alone, {self.n_frontiers} frontiers: model.encoder "
                f"{self.encoder_plain_ms:.1f} ms, encode_fast {self.encoder_fast_ms:.1f} ms "
                f"({self.encoder_plain_ms / self.encoder_fast_ms:.2f}x, bit-identical)",
            ]
        if self.naive_batch_ms is not None and self.naive_one_ms is not None:
            out += [
                f"  naive path, 1 frontier:  {self.naive_one_ms:8.1f} ms",
                f"  naive path, {self.n_frontiers} frontiers: {self.naive_batch_ms:8.1f} ms",
                f"  fast/naive ratio, {self.n_frontiers} frontiers: "
                f"{self.ratio:.1f}x (target >= 5x)",
            ]
        return out


def _best(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up (allocator, oneDNN primitive cache)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * min(times)


def _default_predictor(weights_path: str | Path | None, device: str) -> tuple[Predictor, str]:
    import torch

    from explorer.prediction.configs import CPU
    from explorer.prediction.model import UNet, initialize

    if weights_path is None and shipped(SHIPPED_WEIGHTS).is_file():
        weights_path = shipped(SHIPPED_WEIGHTS)
    if weights_path is not None:
        return Predictor.load(weights_path, device=device), str(weights_path)
    # Timing does not depend on the weights' values: seeded random cpu-config weights.
    model = UNet(CPU.model)
    initialize(model, torch.Generator().manual_seed(0))
    return Predictor(model, device=device), "random cpu-config weights"


def inference_benchmark(
    weights_path: str | Path | None = None,
    *,
    predictor: Predictor | None = None,
    n_frontiers: int = 8,
    n_samples: int = 10,
    repeats: int = 5,
    with_naive: bool = True,
    device: str = "cpu",
    threads: int | None = 1,
) -> InferenceBench:
    """Time the fast (and naive) MC inference; see the module docstring.

    Uses the shipped weights when present (else seeded random weights of the ``cpu``
    configuration: timing does not depend on the values). ``threads``: torch threads for the
    measurement (restored afterwards); None keeps the caller's setting.
    """
    import torch

    old_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        return _measure(
            weights_path, predictor, n_frontiers, n_samples, repeats, with_naive, device
        )
    finally:
        torch.set_num_threads(old_threads)


def _measure(
    weights_path: str | Path | None,
    predictor: Predictor | None,
    n_frontiers: int,
    n_samples: int,
    repeats: int,
    with_naive: bool,
    device: str,
) -> InferenceBench:
    import torch

    name = "given predictor"
    if predictor is None:
        predictor, name = _default_predictor(weights_path, device)
    rng = np.random.default_rng(0)
    shape = (240, 240)
    log_odds = rng.normal(0.0, 1.0, shape).astype(np.float32)
    observed = rng.random(shape) < 0.5
    log_odds[~observed] = 0.0
    centroids = rng.uniform(40, 200, (n_frontiers, 2))

    def run(c: np.ndarray, fast: bool) -> Callable[[], object]:
        return lambda: predictor.predict(
            log_odds, observed, c, seed=0, step=1, n_samples=n_samples, fast=fast
        )

    crops = predictor.inputs(log_odds, observed, centroids)
    with torch.no_grad():
        encoder_plain = _best(lambda: predictor.model.encoder(crops), repeats)
    encoder_fast = _best(lambda: encode_fast(predictor.model, crops), repeats)
    fast_one = _best(run(centroids[:1], True), repeats)
    fast_batch = _best(run(centroids, True), repeats)
    naive_one = naive_batch = None
    if with_naive:
        naive_one = _best(run(centroids[:1], False), max(1, repeats // 2))
        naive_batch = _best(run(centroids, False), max(1, repeats // 2))
    return InferenceBench(
        model=name,
        device=predictor.device,
        threads=torch.get_num_threads(),
        n_samples=n_samples,
        n_frontiers=n_frontiers,
        fast_one_ms=fast_one,
        fast_batch_ms=fast_batch,
        naive_batch_ms=naive_batch,
        naive_one_ms=naive_one,
        encoder_plain_ms=encoder_plain,
        encoder_fast_ms=encoder_fast,
    )


@dataclass(frozen=True)
class ModelCost:
    """The network's time per frontier of one named prediction model (best of repeats)."""

    name: str
    n_samples: int
    mc_dropout_blocks: int
    encoder_ms: float  # wall, per frontier
    decoder_ms: float  # wall, per frontier: the n_s decoder passes and the moments
    encoder_cpu_ms: float  # the same in this process's CPU time
    decoder_cpu_ms: float

    def line(self) -> str:
        blocks = "all 5 blocks" if self.mc_dropout_blocks >= 5 else "the last block"
        if 1 < self.mc_dropout_blocks < 5:
            blocks = f"the last {self.mc_dropout_blocks} blocks"
        return (
            f"  {self.name:5} (MC dropout in {blocks}, n_s = {self.n_samples}): encoder "
            f"{self.encoder_ms:.1f}; {self.encoder_cpu_ms:.1f} ms, decoder passes "
            f"{self.decoder_ms:.1f}; {self.decoder_cpu_ms:.1f} ms, total "
            f"{self.encoder_ms + self.decoder_ms:.1f}; "
            f"{self.encoder_cpu_ms + self.decoder_cpu_ms:.1f} ms per frontier"
        )


def _best_wall_cpu(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Best wall and best CPU seconds of ``fn`` over ``repeats`` runs after one warm-up."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def _model_cost(name: str, n_frontiers: int, repeats: int) -> ModelCost:
    from explorer.config import PREDICTION_MODELS
    from explorer.paths import resolve_data_path
    from explorer.prediction.fast import decode_fast
    from explorer.prediction.infer import _moments, dropout_generator

    spec = PREDICTION_MODELS[name]
    k = spec.mc_dropout_blocks
    predictor = Predictor.load(resolve_data_path(spec.weights_path), mc_blocks=k)
    rng = np.random.default_rng(0)
    shape = (240, 240)
    log_odds = rng.normal(0.0, 1.0, shape).astype(np.float32)
    observed = rng.random(shape) < 0.5
    log_odds[~observed] = 0.0
    x = predictor.inputs(log_odds, observed, rng.uniform(40, 200, (n_frontiers, 2)))
    model = predictor.model
    keeps = model.draw_keep_masks(dropout_generator(0, 1), (spec.n_samples, n_frontiers))
    feats = encode_fast(model, x)
    enc = _best_wall_cpu(lambda: encode_fast(model, x), repeats)
    dec = _best_wall_cpu(
        lambda: _moments(decode_fast(model, feats, keeps, folded=predictor.folded, mc_blocks=k)),
        repeats,
    )
    per = 1e3 / n_frontiers
    return ModelCost(
        name=name,
        n_samples=spec.n_samples,
        mc_dropout_blocks=k,
        encoder_ms=enc[0] * per,
        decoder_ms=dec[0] * per,
        encoder_cpu_ms=enc[1] * per,
        decoder_cpu_ms=dec[1] * per,
    )


def model_costs(
    names: tuple[str, ...] | None = None, *, n_frontiers: int = 8, repeats: int = 5
) -> list[ModelCost]:
    """Encoder and decoder time per frontier of each named prediction model
    (explorer.config.PREDICTION_MODELS) on the same synthetic crops, one thread."""
    import torch

    from explorer.config import PREDICTION_MODELS

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return [
            _model_cost(name, n_frontiers, repeats) for name in names or tuple(PREDICTION_MODELS)
        ]
    finally:
        torch.set_num_threads(old)
