"""The map: grid geometry, ray traversal and the log-odds occupancy map (docs/method.md section 3).

- :mod:`explorer.mapping.grid`: :class:`GridGeometry`, the one world <-> cell conversion;
- :mod:`explorer.mapping.raycast`: Amanatides-Woo traversal and beam directions;
- :mod:`explorer.mapping.occupancy`: :class:`OccupancyMap`, the clamped log-odds map.

The names are loaded on first use: the records (and through them the recorder) need only the
numba-free :mod:`explorer.mapping.grid`, and importing it must not compile the ray kernels.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from explorer.mapping.grid import GridGeometry
    from explorer.mapping.occupancy import OccupancyMap
    from explorer.mapping.raycast import beam_angles, traverse

__all__ = ["GridGeometry", "OccupancyMap", "beam_angles", "traverse"]

_HOME = {
    "GridGeometry": "explorer.mapping.grid",
    "OccupancyMap": "explorer.mapping.occupancy",
    "beam_angles": "explorer.mapping.raycast",
    "traverse": "explorer.mapping.raycast",
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_HOME[name]), name)
