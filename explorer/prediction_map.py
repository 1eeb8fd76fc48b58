"""The prediction map (SPEC section 6): the OGM with predicted areas filled in.

Pure numpy, no torch: it turns a :class:`~explorer.records.PredictionSet` (each frontier's
80 x 80 mean and MC variance) into the two layers the PI_* metrics read. Unknown cells of
the current map inside at least one frontier's area take the mean over the frontiers whose
areas cover them (of the predicted probabilities, and of the variances); every other cell
keeps the current map's probability and has variance 0.
"""

from __future__ import annotations

import numpy as np

from explorer.records import PredictionSet


def prediction_layers(
    prob: np.ndarray, unknown: np.ndarray, prediction: PredictionSet
) -> tuple[np.ndarray, np.ndarray]:
    """(pred_prob, pred_var), both (H, W) float64.

    ``prob``: (H, W) float64 current-map probability; ``unknown``: (H, W) bool.
    """
    h, w = prob.shape
    total = np.zeros((h, w), np.float64)
    total_var = np.zeros((h, w), np.float64)
    count = np.zeros((h, w), np.int32)
    if prediction.mean.shape[0]:
        area = prediction.mean.shape[1]
        for (i0, j0), mean, var in zip(
            prediction.offsets_ij, prediction.mean, prediction.variance, strict=True
        ):
            # Clip the patch to the map: areas of frontiers near the edge stick out.
            a0, b0 = max(0, -int(i0)), max(0, -int(j0))
            a1, b1 = min(area, h - int(i0)), min(area, w - int(j0))
            if a1 <= a0 or b1 <= b0:
                continue
            rows = slice(int(i0) + a0, int(i0) + a1)
            cols = slice(int(j0) + b0, int(j0) + b1)
            total[rows, cols] += mean[a0:a1, b0:b1]
            total_var[rows, cols] += var[a0:a1, b0:b1]
            count[rows, cols] += 1
    covered = unknown & (count > 0)
    pred_prob = prob.astype(np.float64, copy=True)
    pred_var = np.zeros((h, w), np.float64)
    pred_prob[covered] = total[covered] / count[covered]
    pred_var[covered] = total_var[covered] / count[covered]
    return pred_prob, pred_var
