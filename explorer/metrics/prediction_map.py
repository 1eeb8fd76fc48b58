"""The prediction map (docs/method.md section 6): the OGM with predicted areas filled in.

Pure numpy, no torch: it turns a :class:`~explorer.records.PredictionSet` (each frontier's
80 x 80 mean and MC variance, averaged on the grid by
:meth:`~explorer.records.PredictionSet.on_grid`) into the two layers the PI_* metrics read.
Unknown cells of the current map inside at least one frontier's area take the mean over the
frontiers whose areas cover them (of the predicted probabilities, and of the variances); every
other cell keeps the current map's probability and has variance 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from explorer.metrics.scoring import MapLayers
from explorer.records import PredictionSet


def prediction_layers(
    prob: np.ndarray, unknown: np.ndarray, prediction: PredictionSet
) -> tuple[np.ndarray, np.ndarray]:
    """(pred_prob, pred_var), both (H, W) float64.

    ``prob``: (H, W) float64 current-map probability; ``unknown``: (H, W) bool.
    """
    merged = prediction.on_grid(prob.shape)
    covered = unknown & (merged.count > 0)
    pred_prob = prob.astype(np.float64, copy=True)
    pred_var = np.zeros(prob.shape, np.float64)
    pred_prob[covered] = merged.mean[covered]
    pred_var[covered] = merged.variance[covered]
    return pred_prob, pred_var


def decision_layers(
    log_odds: np.ndarray, observed: np.ndarray, prediction: PredictionSet | None
) -> MapLayers:
    """The layers every metric of a decision step reads: the map, plus the prediction map.

    The rollout scores viewpoints on these and analysis recomputes the logged values from the
    same function, so online and offline values agree bit for bit.
    """
    base = MapLayers.from_map(log_odds, observed)
    if prediction is None:
        return base
    pred_prob, pred_var = prediction_layers(base.prob, base.unknown, prediction)
    return dataclasses.replace(base, pred_prob=pred_prob, pred_var=pred_var)
