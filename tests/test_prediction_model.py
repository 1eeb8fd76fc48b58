"""U-Net shapes, MC dropout, and the fast MC path against the naive one."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from explorer.prediction.configs import CPU, PAPER
from explorer.prediction.crops import AREA_SIZE
from explorer.prediction.infer import (
    Predictor,
    dropout_generator,
    mc_predict_fast,
    mc_predict_naive,
)
from explorer.prediction.model import UNet
from tests.prediction_helpers import random_map, tiny_model


def test_unet_output_shape_and_dropout_masks_shapes() -> None:
    model = tiny_model(96)
    keeps = model.draw_keep_masks(torch.Generator().manual_seed(1), (3,))
    assert [k.shape for k in keeps] == [(3, c) for c in model.config.decoder_widths]
    out = model(torch.rand(3, 4, 96, 96, generator=torch.Generator().manual_seed(2)), keeps)
    assert out.shape == (3, 1, 96, 96)


def test_paper_and_cpu_configs_build() -> None:
    # The paper's encoder is ResNet-18 with a 4-channel stem (11.2 M + the decoder).
    paper = UNet(PAPER.model)
    assert paper.state_dict()["encoder.stem.0.weight"].shape == (64, 4, 7, 7)
    assert paper.state_dict()["encoder.stages.3.1.conv2.weight"].shape == (512, 512, 3, 3)
    assert PAPER.train.batch_size == 128 and PAPER.train.epochs == 100
    assert PAPER.model.input_size == 256 and PAPER.model.dropout_p == 0.2
    assert CPU.model.area_size == AREA_SIZE


def test_mc_dropout_keep_rate_and_scaling() -> None:
    model = tiny_model(96)
    keeps = model.draw_keep_masks(torch.Generator().manual_seed(3), (4000,))
    rate = float(torch.cat([k.flatten() for k in keeps]).mean())
    assert abs(rate - 0.8) < 0.01
    x = torch.ones(2, 5, 3, 3)
    keep = torch.tensor([[1.0, 0, 1, 1, 0], [0, 0, 0, 0, 1]])
    y = model.decoder[0].dropout(x, keep)
    assert torch.allclose(y[:, :, 0, 0], keep / 0.8)


@pytest.mark.parametrize("input_size", [96, 160])
@pytest.mark.parametrize("n_frontiers", [1, 3])
def test_fast_path_equals_naive_path(input_size: int, n_frontiers: int) -> None:
    # 96: the area's windows reach the image border at every level (zero padding must match);
    # 160: interior windows at the fine levels.
    model = tiny_model(input_size, seed=input_size)
    gen = torch.Generator().manual_seed(5)
    x = (torch.rand(n_frontiers, 4, input_size, input_size, generator=gen) > 0.5).float()
    keeps = model.draw_keep_masks(dropout_generator(7, 2), (10, n_frontiers))
    naive = mc_predict_naive(model, x, keeps)
    fast = mc_predict_fast(model, x, keeps, frontiers_per_chunk=2)
    assert naive.mean.shape == (n_frontiers, AREA_SIZE, AREA_SIZE)
    assert float(naive.variance.max()) > 1e-4  # the masks really differ between passes
    assert torch.allclose(fast.mean, naive.mean, atol=1e-5, rtol=0)
    assert torch.allclose(fast.variance, naive.variance, atol=1e-5, rtol=0)


def test_moments_are_mean_and_population_variance() -> None:
    model = tiny_model(96)
    x = torch.rand(1, 4, 96, 96, generator=torch.Generator().manual_seed(8))
    keeps = model.draw_keep_masks(dropout_generator(0, 0), (4, 1))
    with torch.no_grad():
        passes = torch.stack(
            [torch.sigmoid(model(x, [k[s] for k in keeps]))[0, 0, 8:88, 8:88] for s in range(4)]
        )
    result = mc_predict_naive(model, x, keeps)
    # The paper's eq.: Var = mean(f^2) - mean(f)^2 (divides by n_s, not n_s - 1).
    expected_var = (passes**2).mean(0) - passes.mean(0) ** 2
    assert torch.allclose(result.mean[0], passes.mean(0), atol=1e-6)
    assert torch.allclose(result.variance[0], expected_var, atol=1e-6)


def test_predictor_determinism_and_prediction_set() -> None:
    predictor = Predictor(tiny_model(96))
    log_odds, observed = random_map((120, 150))
    centroids = np.array([[60.2, 75.5], [3.0, 140.7]])  # the second is at the map edge
    a = predictor.predict(log_odds, observed, centroids, seed=3, step=4)
    b = predictor.predict(log_odds, observed, centroids, seed=3, step=4)
    c = predictor.predict(log_odds, observed, centroids, seed=3, step=5)
    naive = predictor.predict(log_odds, observed, centroids, seed=3, step=4, fast=False)
    assert a.offsets_ij.dtype == np.int32 and a.mean.dtype == np.float32
    assert a.mean.shape == a.variance.shape == (2, 80, 80)
    np.testing.assert_array_equal(a.offsets_ij, [[20, 36], [-37, 101]])
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.variance, b.variance)
    assert not np.array_equal(a.variance, c.variance)
    np.testing.assert_allclose(naive.mean, a.mean, atol=1e-5)
    np.testing.assert_allclose(naive.variance, a.variance, atol=1e-5)
    assert ((a.mean >= 0) & (a.mean <= 1)).all() and (a.variance >= 0).all()


def test_predictor_no_frontiers_gives_empty_set() -> None:
    predictor = Predictor(tiny_model(96))
    log_odds, observed = random_map((50, 50))
    empty = predictor.predict(log_odds, observed, np.zeros((0, 2)), seed=0, step=0)
    assert empty.mean.shape == (0, 80, 80) and empty.offsets_ij.shape == (0, 2)


def test_dropout_generator_streams_differ_by_seed_and_step() -> None:
    draws = {
        (seed, step): torch.rand(4, generator=dropout_generator(seed, step)).tolist()
        for seed in (0, 1)
        for step in (0, 1)
    }
    assert len({tuple(v) for v in draws.values()}) == 4
    assert draws[(0, 1)] == torch.rand(4, generator=dropout_generator(0, 1)).tolist()


def test_inference_benchmark_reports_fast_and_naive_times() -> None:
    from explorer.training.latency import inference_benchmark

    bench = inference_benchmark(predictor=Predictor(tiny_model(96)), n_frontiers=2, repeats=1)
    assert bench.fast_one_ms > 0 and bench.naive_batch_ms is not None
    assert bench.ratio == bench.naive_batch_ms / bench.fast_batch_ms
    assert any("ratio" in line for line in bench.lines())
    assert bench.encoder_plain_ms is not None and bench.encoder_fast_ms is not None
    assert bench.encoder_plain_ms > 0 and bench.encoder_fast_ms > 0
    assert any("encode_fast" in line for line in bench.lines())
