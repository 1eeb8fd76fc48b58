"""MC-dropout inference: the naive reference path, the fast path, and :class:`Predictor`.

Both paths return, per frontier, the mean and the population variance (1/n_s, the paper's
equation) of the n_s sigmoid outputs over the central ``area_size`` x ``area_size`` cells.
Both consume the same dropout masks, drawn by :meth:`UNet.draw_keep_masks` with shape
``(n_s, F, C)`` from a generator seeded by :func:`dropout_generator` (run seed, step).

The fast path (:mod:`explorer.prediction.fast`) runs the encoder once per frontier and the
n_s decoder passes of all frontiers as batches, on only the cells the area depends on; it is
exact up to float rounding, which a test checks against the naive path.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from explorer.prediction import crops
from explorer.prediction.fast import FoldedBlock, decode_fast, encode_fast, fold_block
from explorer.prediction.model import UNet, expectation_masks
from explorer.records import PredictionSet


def dropout_generator(seed: int, step: int, *, device: str = "cpu") -> torch.Generator:
    """The torch generator of the dropout masks of one decision step.

    Seeded from ``SeedSequence(seed, spawn_key=(step,))`` so that every step has its own
    independent stream and a run replays exactly.
    """
    state = np.random.SeedSequence(int(seed), spawn_key=(int(step),)).generate_state(2, np.uint32)
    gen = torch.Generator(device=device)
    gen.manual_seed((int(state[0]) << 32 | int(state[1])) & (2**63 - 1))
    return gen


@dataclass(frozen=True)
class McResult:
    """Mean and population variance of the n_s passes over the area."""

    mean: torch.Tensor  # (F, A, A) float32, occupancy probability
    variance: torch.Tensor  # (F, A, A) float32, >= 0


def _moments(probs: torch.Tensor) -> McResult:
    """probs (n_s, F, A, A) -> mean and population variance over the passes."""
    mean = probs.mean(dim=0)
    variance = ((probs - mean) ** 2).mean(dim=0)
    return McResult(mean=mean, variance=variance)


@dataclass
class NetworkStats:
    """Running totals of a :class:`Predictor`'s fast-path calls (wall seconds; benchmarks)."""

    frontiers: int = 0
    encoder_s: float = 0.0
    decoder_s: float = 0.0
    """The n_s MC-dropout decoder passes and the moments."""


@torch.no_grad()
def mc_predict_naive(model: UNet, x: torch.Tensor, keeps: list[torch.Tensor]) -> McResult:
    """Reference: n_s full forward passes of the whole batch, pass s using masks ``keeps[k][s]``.

    x: ``(F, 4, S, S)``; keeps: per block ``(n_s, F, C_k)``.
    """
    n_samples = keeps[0].shape[0]
    a0 = model.config.area_start
    a1 = a0 + model.config.area_size
    outs = []
    for s in range(n_samples):
        logits = model(x, [k[s] for k in keeps])
        outs.append(torch.sigmoid(logits[:, 0, a0:a1, a0:a1]))
    return _moments(torch.stack(outs))


@torch.no_grad()
def mc_predict_fast(
    model: UNet,
    x: torch.Tensor,
    keeps: list[torch.Tensor],
    *,
    frontiers_per_chunk: int = 2,
    folded: list[FoldedBlock] | None = None,
    stats: NetworkStats | None = None,
    mc_blocks: int | None = None,
) -> McResult:
    """Same result as :func:`mc_predict_naive` to float rounding (see :mod:`fast`).

    ``folded``: the model's :func:`fold_block` results, if the caller caches them.
    ``stats``: totals to add this call's encoder and decoder wall times to.
    ``mc_blocks``: MC dropout in the last this many decoder blocks only (default all); the
    same as the naive path with :func:`expectation_masks`.
    """
    t0 = time.perf_counter()
    feats = encode_fast(model, x)
    t1 = time.perf_counter()
    probs = decode_fast(
        model,
        feats,
        keeps,
        folded=folded,
        frontiers_per_chunk=frontiers_per_chunk,
        mc_blocks=mc_blocks,
    )
    result = _moments(probs)
    if stats is not None:
        stats.frontiers += int(x.shape[0])
        stats.encoder_s += t1 - t0
        stats.decoder_s += time.perf_counter() - t1
    return result


def resolve_device(device: str) -> str:
    """``auto`` -> ``cuda`` when a GPU is present, else ``cpu``; other names pass through."""
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    from explorer.errors import InputError

    if device not in ("cpu", "cuda"):
        raise InputError(f"device must be cpu, cuda or auto, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError(
            "device cuda was asked for, but this torch has no CUDA device; use cpu or auto"
        )
    return device


class Predictor:
    """The trained network in eval mode with MC dropout; one call predicts a whole step."""

    def __init__(
        self,
        model: UNet,
        *,
        device: str = "cpu",
        weights_sha256: str = "",
        weights_pin: str = "",
        mc_blocks: int | None = None,
    ) -> None:
        self.model = model.eval().to(device)
        self.mc_blocks = mc_blocks
        """MC dropout in the last this many decoder blocks only (None: all of them); the
        earlier ones run once per frontier with dropout's expectation."""
        self.weights_sha256 = weights_sha256
        """sha256 of the weights file loaded ("" when built from a model in memory)."""
        self.weights_pin = weights_pin
        """What checked those bytes (explorer.prediction.weights.PINS; "" from memory)."""
        self.device = device
        self.config = model.config
        # Eval-mode weights are fixed: fold BN and build the phase kernels once.
        self.folded = [fold_block(b) for b in self.model.decoder]
        self._stats = NetworkStats()

    def network_stats(self) -> NetworkStats:
        """A copy of the fast path's running totals since this predictor was built."""
        return replace(self._stats)

    @staticmethod
    def load(
        weights_path: str | Path, *, device: str = "cpu", mc_blocks: int | None = None
    ) -> Predictor:
        """Load a safetensors weights file; InputError on a missing/corrupt/mismatched file."""
        from explorer.prediction.weights import load_weights

        dev = resolve_device(device)
        loaded = load_weights(weights_path, device=dev)
        return Predictor(
            loaded.model,
            device=dev,
            weights_sha256=loaded.sha256,
            weights_pin=loaded.pin,
            mc_blocks=mc_blocks,
        )

    def inputs(
        self, log_odds: np.ndarray, observed: np.ndarray, centroids_ij: np.ndarray
    ) -> torch.Tensor:
        """(F, 4, S, S) float32 network input at the model's crop size."""
        codes = crops.input_codes(log_odds, observed, centroids_ij, size=self.config.input_size)
        x = crops.codes_to_input(codes, area_size=self.config.area_size)
        return torch.from_numpy(x).to(self.device)

    def predict(
        self,
        log_odds: np.ndarray,  # (H, W) float32, 0 = unknown prior
        observed: np.ndarray,  # (H, W) bool
        centroids_ij: np.ndarray,  # (F, 2) float (row, col) frontier centroids
        *,
        seed: int,
        step: int,
        n_samples: int = 10,
        fast: bool = True,
    ) -> PredictionSet:
        """Mean and MC variance of each frontier's central area (see :mod:`crops` geometry).

        Dropout masks come from :func:`dropout_generator` (seed, step): same arguments, same
        output. ``fast=False`` runs the naive reference path (same masks, same result).
        """
        centroids = np.asarray(centroids_ij, dtype=np.float64).reshape(-1, 2)
        area = self.config.area_size
        if centroids.shape[0] == 0:
            return PredictionSet.empty(area)
        x = self.inputs(log_odds, observed, centroids)
        gen = dropout_generator(seed, step)
        keeps = self.model.draw_keep_masks(gen, (n_samples, centroids.shape[0]))
        if fast:
            result = mc_predict_fast(
                self.model,
                x,
                keeps,
                folded=self.folded,
                stats=self._stats,
                mc_blocks=self.mc_blocks,
            )
        else:
            keeps = expectation_masks(self.model, keeps, self.mc_blocks)
            result = mc_predict_naive(self.model, x, keeps)
        return PredictionSet(
            offsets_ij=crops.area_offset_ij(centroids, area_size=area),
            mean=result.mean.cpu().numpy().astype(np.float32),
            variance=result.variance.cpu().numpy().astype(np.float32),
        )
