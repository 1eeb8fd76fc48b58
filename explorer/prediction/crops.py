"""Network input and target crops around frontier centroids (docs/method.md section 6).

Geometry, used by the dataset, the predictor and the prediction map:

- The crop centre of a frontier is the map cell ``c = floor(centroid_ij + 0.5)`` (round half
  up, per axis).
- A crop of side S (256 stored, the model may use a smaller centred S) covers map cells
  ``[c - S/2, c + S/2)`` in both axes: crop cell (S/2, S/2) is the centre cell. A smaller crop is
  therefore exactly the centre of the larger one.
- The predicted area is the central ``A x A`` (A = 80) cells: crop cells
  ``[S/2 - A/2, S/2 + A/2)``, i.e. map cells ``[c - A/2, c + A/2)``; :func:`area_offset_ij`
  returns ``c - A/2``, the map cell of the area's [0, 0] (it may lie outside the map).

Cell states are coded as uint8 (:data:`FREE`, :data:`OCCUPIED`, :data:`UNKNOWN`, and
:data:`UNDECIDED` for an observed cell at exactly p = 0.5, which is neither free nor occupied
and so sets no channel). Outside the map counts as unknown in the input and as occupied in the
target.
"""

from __future__ import annotations

import numpy as np

CROP_SIZE = 256
"""Side of the stored crops (the paper's input)."""
AREA_SIZE = 80
"""Side of the predicted area."""

FREE, OCCUPIED, UNKNOWN, UNDECIDED = 0, 1, 2, 3


def crop_centers_ij(centroids_ij: np.ndarray) -> np.ndarray:
    """(F, 2) float (row, col) centroids -> (F, 2) int64 centre cells (round half up)."""
    c = np.asarray(centroids_ij, dtype=np.float64).reshape(-1, 2)
    return np.floor(c + 0.5).astype(np.int64)


def area_offset_ij(centroids_ij: np.ndarray, *, area_size: int = AREA_SIZE) -> np.ndarray:
    """(F, 2) int32 map (row, col) of each predicted area's [0, 0] cell."""
    return (crop_centers_ij(centroids_ij) - area_size // 2).astype(np.int32)


def state_codes(log_odds: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """(H, W) float32 log-odds + (H, W) bool observed -> (H, W) uint8 cell codes."""
    codes = np.full(log_odds.shape, UNKNOWN, np.uint8)
    codes[observed] = UNDECIDED
    codes[observed & (log_odds < 0)] = FREE
    codes[observed & (log_odds > 0)] = OCCUPIED
    return codes


def extract_crops(
    grid: np.ndarray, centers_ij: np.ndarray, *, size: int, fill: int | bool
) -> np.ndarray:
    """Square crops of side ``size`` of a 2-D grid around each centre: ``(F, size, size)``.

    Cells outside the grid take ``fill``. Vectorised: the grid is padded once and the crops
    are gathered from a strided window view, so there is no loop over cells or frontiers.
    """
    centers = np.asarray(centers_ij, dtype=np.int64).reshape(-1, 2)
    if centers.shape[0] == 0:
        return np.zeros((0, size, size), grid.dtype)
    half = size // 2
    h, w = grid.shape
    # Enough padding for every crop, including centres that lie outside the grid.
    over = max(0, int(-centers.min()), int(centers[:, 0].max()) - (h - 1))
    over = max(over, int(centers[:, 1].max()) - (w - 1))
    pad = half + over
    padded = np.pad(grid, pad, mode="constant", constant_values=fill)
    views = np.lib.stride_tricks.sliding_window_view(padded, (size, size))
    top = centers - half + pad  # top-left of each crop in padded coordinates
    return np.ascontiguousarray(views[top[:, 0], top[:, 1]])


def input_codes(
    log_odds: np.ndarray, observed: np.ndarray, centroids_ij: np.ndarray, *, size: int = CROP_SIZE
) -> np.ndarray:
    """(F, size, size) uint8 cell codes of the input crops (outside the map = unknown)."""
    codes = state_codes(log_odds, observed)
    return extract_crops(codes, crop_centers_ij(centroids_ij), size=size, fill=UNKNOWN)


def target_crops(
    gt_occupied: np.ndarray, centroids_ij: np.ndarray, *, size: int = CROP_SIZE
) -> np.ndarray:
    """(F, size, size) bool ground-truth occupancy crops (outside the map = occupied)."""
    grid = np.asarray(gt_occupied, dtype=bool)
    return extract_crops(grid, crop_centers_ij(centroids_ij), size=size, fill=True)


def center_crop(crops: np.ndarray, size: int) -> np.ndarray:
    """The central ``size`` x ``size`` of ``(..., S, S)`` crops (same centre cell)."""
    s = crops.shape[-1]
    if size == s:
        return crops
    lo = s // 2 - size // 2
    return crops[..., lo : lo + size, lo : lo + size]


def codes_to_input(codes: np.ndarray, *, area_size: int = AREA_SIZE) -> np.ndarray:
    """(N, S, S) uint8 codes -> (N, 4, S, S) float32 network input.

    Channels: free, occupied, unknown, predicted-area mask (1 in the central area).
    """
    n, s, _ = codes.shape
    x = np.zeros((n, 4, s, s), np.float32)
    x[:, 0] = codes == FREE
    x[:, 1] = codes == OCCUPIED
    x[:, 2] = codes == UNKNOWN
    lo = (s - area_size) // 2
    x[:, 3, lo : lo + area_size, lo : lo + area_size] = 1.0
    return x


def area_of(crops: np.ndarray, *, area_size: int = AREA_SIZE) -> np.ndarray:
    """The central area ``(..., A, A)`` of ``(..., S, S)`` crops."""
    return center_crop(crops, area_size)
