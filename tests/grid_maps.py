"""Small occupancy grids made by the project, committed under tests/data/grids/.

Run ``python -m tests.grid_maps`` to rewrite the files; tests check that the committed files are
what these functions produce. Pixel values follow map_server images: 0 = occupied (black),
254 = free (white), 205 = unknown (grey); row 0 is the image's top row.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

GRID_DIR = Path(__file__).resolve().parent / "data" / "grids"
RES = 0.05
OCC, FREE, UNKNOWN = 0, 254, 205


def _box(img: np.ndarray, x0: float, y0: float, x1: float, y1: float, value: int) -> None:
    """Fill the world box [x0, x1] x [y0, y1] (metres, y up) of a top-row-first image."""
    h = img.shape[0]
    j0, j1 = round(x0 / RES), round(x1 / RES)
    i0, i1 = h - round(y1 / RES), h - round(y0 / RES)
    img[i0:i1, j0:j1] = value


def _walls(img: np.ndarray, x0: float, y0: float, x1: float, y1: float, t: float) -> None:
    """A rectangle of walls of thickness t (outer box [x0, x1] x [y0, y1])."""
    _box(img, x0, y0, x1, y0 + t, OCC)
    _box(img, x0, y1 - t, x1, y1, OCC)
    _box(img, x0, y0, x0 + t, y1, OCC)
    _box(img, x1 - t, y0, x1, y1, OCC)


def ring_corridor() -> np.ndarray:
    """A 1.2 m ring corridor around an island of two rooms, each with a door onto the ring.

    9 x 8 m at 0.05 m; unknown outside the outer wall. The island's core wall would be lost by
    any single-polygon conversion.
    """
    w, h = 9.0, 8.0
    img = np.full((round(h / RES), round(w / RES)), UNKNOWN, np.uint8)
    _box(img, 0.5, 0.5, 8.5, 7.5, FREE)
    _walls(img, 0.5, 0.5, 8.5, 7.5, 0.1)
    # Island: walls from (1.8, 1.8) to (7.2, 6.2), split into two rooms by a wall at x = 4.5.
    _walls(img, 1.8, 1.8, 7.2, 6.2, 0.1)
    _box(img, 4.45, 1.8, 4.55, 6.2, OCC)
    # Doors (0.8 m) from the ring into each room.
    _box(img, 2.6, 1.8, 3.4, 1.9, FREE)
    _box(img, 5.6, 6.1, 6.4, 6.2, FREE)
    # A pillar in the ring and a table in one room.
    _box(img, 7.6, 3.8, 7.9, 4.1, OCC)
    _box(img, 5.6, 3.0, 6.4, 3.6, OCC)
    return img


def two_rooms_png() -> np.ndarray:
    """6 x 5 m: two rooms joined by a 0.9 m door, a pillar in one, white all around."""
    img = np.full((round(5.0 / RES), round(6.0 / RES)), FREE, np.uint8)
    _walls(img, 0.3, 0.3, 5.7, 4.7, 0.1)
    _box(img, 3.0, 0.3, 3.1, 4.7, OCC)
    _box(img, 3.0, 2.0, 3.1, 2.9, FREE)
    _box(img, 1.4, 3.2, 1.7, 3.5, OCC)
    return img


def kth_like_npy() -> np.ndarray:
    """KTH-style ``occ_map.npy`` (0 = occupied, 254 = free, outside free too): an L-shaped
    office of three rooms, 7 x 6 m."""
    img = np.full((round(6.0 / RES), round(7.0 / RES)), FREE, np.uint8)
    _walls(img, 0.4, 0.4, 6.6, 3.4, 0.1)
    _walls(img, 0.4, 3.3, 3.4, 5.6, 0.1)
    _box(img, 1.2, 3.3, 2.2, 3.4, FREE)  # door between the L's arms
    _box(img, 3.5, 0.4, 3.6, 3.4, OCC)  # wall splitting the bottom arm
    _box(img, 3.5, 1.2, 3.6, 2.1, FREE)  # its door
    return img


def write_all(folder: Path = GRID_DIR) -> list[Path]:
    """Write ring.yaml + ring.pgm, two_rooms.png and kth_office.npy into ``folder``."""
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(ring_corridor(), mode="L").save(folder / "ring.pgm", format="PPM")
    (folder / "ring.yaml").write_text(
        "image: ring.pgm\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )
    Image.fromarray(two_rooms_png(), mode="L").save(folder / "two_rooms.png", optimize=True)
    np.save(folder / "kth_office.npy", kth_like_npy())
    return [folder / n for n in ("ring.yaml", "ring.pgm", "two_rooms.png", "kth_office.npy")]


if __name__ == "__main__":
    for path in write_all():
        print(path)
