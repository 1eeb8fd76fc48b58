"""The map: grid geometry, exact ray traversal and the log-odds occupancy map (method section 3).

- :mod:`explorer.mapping.grid`: :class:`GridGeometry`, the one world <-> cell conversion;
- :mod:`explorer.mapping.raycast`: Amanatides-Woo traversal and beam directions;
- :mod:`explorer.mapping.occupancy`: :class:`OccupancyMap`, the clamped log-odds map.
"""

from explorer.mapping.grid import GridGeometry
from explorer.mapping.occupancy import OccupancyMap
from explorer.mapping.raycast import beam_angles, traverse

__all__ = ["GridGeometry", "OccupancyMap", "beam_angles", "traverse"]
