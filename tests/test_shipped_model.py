"""The shipped weights: the file the card describes, loadable, and a sensible predictor."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np

from explorer.config import PredictionConfig
from explorer.prediction.infer import Predictor

ROOT = Path(__file__).resolve().parents[1]


def test_card_names_the_shipped_file() -> None:
    weights = ROOT / PredictionConfig().weights_path
    card = (weights.parent / "MODEL_CARD.md").read_text()
    digest = re.search(r"sha256 `([0-9a-f]{64})`", card)
    assert digest is not None
    assert hashlib.sha256(weights.read_bytes()).hexdigest() == digest.group(1)


def test_shipped_model_predicts_known_free_space_as_free() -> None:
    predictor = Predictor.load(ROOT / PredictionConfig().weights_path)
    # A 12 m x 12 m room, its left half observed: free inside, walls at the border.
    h = w = 120
    occupied = np.zeros((h, w), bool)
    occupied[[0, -1], :] = True
    occupied[:, [0, -1]] = True
    log_odds = np.where(occupied, 2.0, -2.0).astype(np.float32)
    observed = np.zeros((h, w), bool)
    observed[:, :60] = True
    log_odds[~observed] = 0.0
    pred = predictor.predict(log_odds, observed, np.array([[60.0, 60.0]]), seed=0, step=0)
    assert pred.mean.shape == (1, 80, 80) and pred.variance.shape == (1, 80, 80)
    assert ((pred.mean >= 0) & (pred.mean <= 1)).all() and (pred.variance >= 0).all()
    again = predictor.predict(log_odds, observed, np.array([[60.0, 60.0]]), seed=0, step=0)
    assert np.array_equal(pred.mean, again.mean)
    # Inside the room, known free cells near the centre are predicted free on average.
    assert pred.mean[0, 30:50, 10:30].mean() < 0.5


def test_the_package_pins_the_sha256_the_card_and_sidecar_record() -> None:
    from explorer.paths import SHIPPED_WEIGHTS
    from explorer.prediction.weights import PINNED_SHA256

    weights = ROOT / SHIPPED_WEIGHTS
    card = (weights.parent / "MODEL_CARD.md").read_text()
    sidecar = weights.with_name(weights.name + ".sha256").read_text().split()[0]
    assert PINNED_SHA256[SHIPPED_WEIGHTS] == sidecar
    assert f"sha256 `{PINNED_SHA256[SHIPPED_WEIGHTS]}`" in card
