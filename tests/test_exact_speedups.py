"""Every speed-up that claims to be exact, against its plain form, bit for bit.

The plain forms stay in the code behind a flag (``combined=False`` for the decoder,
``direct=False`` for the camera; see also tests/test_world.py) so that these comparisons keep
running as the code moves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from explorer.config import PredictionConfig
from explorer.prediction.fast import decode_fast
from explorer.prediction.infer import Predictor, dropout_generator
from tests.prediction_helpers import random_map, tiny_model

ROOT = Path(__file__).resolve().parents[1]


def _decode_both(predictor: Predictor, n_frontiers: int, step: int) -> tuple[torch.Tensor, ...]:
    log_odds, observed = random_map((200, 230), seed=step)
    rng = np.random.default_rng(step)
    centroids = np.stack(
        [rng.uniform(-5, 205, n_frontiers), rng.uniform(-5, 235, n_frontiers)], axis=1
    )
    x = predictor.inputs(log_odds, observed, centroids)
    keeps = predictor.model.draw_keep_masks(dropout_generator(1, step), (10, n_frontiers))
    with torch.no_grad():
        feats = predictor.model.encoder(x)
        plain = decode_fast(predictor.model, feats, keeps, folded=predictor.folded, combined=False)
        fast = decode_fast(predictor.model, feats, keeps, folded=predictor.folded)
    return plain, fast


@pytest.mark.parametrize("input_size", [96, 160])
def test_combined_phase_convolution_is_bit_identical_tiny(input_size: int) -> None:
    predictor = Predictor(tiny_model(input_size, seed=input_size))
    for n_frontiers, step in ((1, 0), (3, 1), (5, 2)):
        plain, fast = _decode_both(predictor, n_frontiers, step)
        assert plain.shape == (10, n_frontiers, 80, 80)
        assert torch.equal(plain, fast)


def test_combined_phase_convolution_is_bit_identical_shipped_model() -> None:
    # oneDNN picks its kernels by channel count: check the shipped widths too.
    predictor = Predictor.load(ROOT / PredictionConfig().weights_path)
    for n_frontiers, step in ((1, 3), (4, 4), (7, 5)):
        plain, fast = _decode_both(predictor, n_frontiers, step)
        assert float(plain.std()) > 0.0
        assert torch.equal(plain, fast)
