"""The prediction map (SPEC section 6): the OGM with predicted areas filled in.

Pure numpy, no torch: it turns a :class:`~explorer.records.PredictionSet` (each frontier's
80 x 80 mean and MC variance) into the two layers the PI_* metrics read. Unknown cells of
the current map inside at least one frontier's area take the mean over the frontiers whose
areas cover them (of the predicted probabilities, and of the variances); every other cell
keeps the current map's probability and has variance 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from explorer.metrics.scoring import MapLayers
from explorer.records import PredictionSet


def average_patches(
    prediction: PredictionSet, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Patches on the map grid: (mean, variance, count), each (H, W).

    ``mean``/``variance`` (float64) average the patches covering each cell (0 where none
    does); ``count`` (int32) is how many do. Patches sticking out of the map are clipped.
    """
    h, w = shape
    total = np.zeros((h, w), np.float64)
    total_var = np.zeros((h, w), np.float64)
    count = np.zeros((h, w), np.int32)
    for (i0, j0), mean, var in zip(
        prediction.offsets_ij, prediction.mean, prediction.variance, strict=True
    ):
        a_i, a_j = mean.shape
        r0, r1 = max(int(i0), 0), min(int(i0) + a_i, h)
        c0, c1 = max(int(j0), 0), min(int(j0) + a_j, w)
        if r0 >= r1 or c0 >= c1:
            continue
        src = (slice(r0 - int(i0), r1 - int(i0)), slice(c0 - int(j0), c1 - int(j0)))
        total[r0:r1, c0:c1] += mean[src]
        total_var[r0:r1, c0:c1] += var[src]
        count[r0:r1, c0:c1] += 1
    n = np.maximum(count, 1)
    return total / n, total_var / n, count


def prediction_layers(
    prob: np.ndarray, unknown: np.ndarray, prediction: PredictionSet
) -> tuple[np.ndarray, np.ndarray]:
    """(pred_prob, pred_var), both (H, W) float64.

    ``prob``: (H, W) float64 current-map probability; ``unknown``: (H, W) bool.
    """
    mean, var, count = average_patches(prediction, prob.shape)
    covered = unknown & (count > 0)
    pred_prob = prob.astype(np.float64, copy=True)
    pred_var = np.zeros(prob.shape, np.float64)
    pred_prob[covered] = mean[covered]
    pred_var[covered] = var[covered]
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
