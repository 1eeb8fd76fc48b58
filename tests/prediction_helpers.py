"""Shared tiny-model helpers for the prediction tests (not a test module)."""

from __future__ import annotations

import numpy as np
import torch

from explorer.prediction.model import ModelConfig, UNet, initialize


def tiny_config(input_size: int = 96) -> ModelConfig:
    return ModelConfig(
        input_size=input_size, encoder_widths=(4, 8, 8, 16), decoder_widths=(8, 8, 8, 4, 4)
    )


def tiny_model(input_size: int = 96, seed: int = 0) -> UNet:
    """A tiny U-Net in eval mode with non-trivial BN statistics."""
    model = UNet(tiny_config(input_size))
    gen = torch.Generator().manual_seed(seed)
    initialize(model, gen)
    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    for bn in bns:
        bn.weight.data.copy_(torch.rand(bn.weight.shape, generator=gen) + 0.5)
        bn.bias.data.copy_(torch.rand(bn.bias.shape, generator=gen) - 0.5)
        bn.momentum = 1.0  # the calibration batch's statistics become the running ones
    # Calibrate BN on map-like input so that eval-mode activations have a realistic scale.
    x = (torch.rand(4, 4, input_size, input_size, generator=gen) > 0.5).float()
    with torch.no_grad():
        model.train()(x, model.draw_keep_masks(gen, (4,)))
    for bn in bns:
        bn.momentum = 0.1
    return model.eval()


def random_map(shape: tuple[int, int] = (120, 150), seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(log_odds float32, observed bool) with free, occupied and unknown cells."""
    rng = np.random.default_rng(seed)
    log_odds = rng.normal(0.0, 1.0, shape).astype(np.float32)
    observed = rng.random(shape) < 0.6
    log_odds[~observed] = 0.0
    return log_odds, observed
