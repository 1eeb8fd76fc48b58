"""Crop geometry: centring, the area offset, the map edge, channels and target."""

from __future__ import annotations

import numpy as np

from explorer.prediction import crops


def _map() -> tuple[np.ndarray, np.ndarray]:
    log_odds = np.zeros((30, 40), np.float32)
    observed = np.zeros((30, 40), bool)
    observed[5:20, 5:30] = True
    log_odds[5:20, 5:30] = -1.0  # free
    log_odds[10, 5:30] = 2.0  # an occupied wall row
    observed[25, 35] = True  # observed at exactly p = 0.5: neither free nor occupied
    return log_odds, observed


def test_centre_rounds_half_up_and_area_offset() -> None:
    c = np.array([[10.5, 3.49], [0.0, -0.5], [7.2, 7.8]])
    np.testing.assert_array_equal(crops.crop_centers_ij(c), [[11, 3], [0, 0], [7, 8]])
    np.testing.assert_array_equal(crops.area_offset_ij(c), [[-29, -37], [-40, -40], [-33, -32]])
    assert crops.area_offset_ij(c).dtype == np.int32


def test_crop_cell_half_is_the_centre_cell_and_outside_is_unknown() -> None:
    log_odds, observed = _map()
    codes = crops.state_codes(log_odds, observed)
    centroid = np.array([[10.2, 6.6]])  # centre cell (10, 7): on the wall, near the map corner
    for size in (256, 96):
        crop = crops.input_codes(log_odds, observed, centroid, size=size)[0]
        h = size // 2
        assert crop.shape == (size, size)
        # crop cell (h + di, h + dj) is map cell (10 + di, 7 + dj).
        np.testing.assert_array_equal(crop[h - 10 : h + 20, h - 7 : h + 33], codes)
        assert crop[h, h] == crops.OCCUPIED
        outside = np.ones((size, size), bool)
        outside[h - 10 : h + 20, h - 7 : h + 33] = False
        assert (crop[outside] == crops.UNKNOWN).all()
    # The smaller crop is exactly the centre of the stored one.
    big = crops.input_codes(log_odds, observed, centroid, size=256)
    np.testing.assert_array_equal(
        crops.center_crop(big, 64), crops.input_codes(log_odds, observed, centroid, size=64)
    )


def test_centroid_outside_the_map_is_all_unknown() -> None:
    log_odds, observed = _map()
    crop = crops.input_codes(log_odds, observed, np.array([[500.0, -400.0]]), size=32)
    assert (crop == crops.UNKNOWN).all()


def test_channels_and_area_mask() -> None:
    log_odds, observed = _map()
    codes = crops.input_codes(log_odds, observed, np.array([[15.0, 20.0]]), size=96)
    x = crops.codes_to_input(codes)
    assert x.shape == (1, 4, 96, 96) and x.dtype == np.float32
    # free, occupied, unknown are disjoint; the undecided cell sets none of them.
    assert x[0, :3].sum(axis=0).max() == 1.0
    h = 48
    assert x[0, :3, h + 25 - 15, h + 35 - 20].sum() == 0.0
    assert x[0, 3].sum() == 80 * 80
    assert x[0, 3, 8:88, 8:88].all()


def test_target_outside_is_occupied() -> None:
    gt = np.zeros((30, 40), bool)
    gt[0, :] = True
    t = crops.target_crops(gt, np.array([[2.0, 20.0]]), size=16)[0]
    assert t.dtype == bool
    # crop rows 0..5 are map rows -6..-1 (outside: occupied), row 6 is map row 0 (wall).
    assert t[:7].all() and not t[7:].any()
