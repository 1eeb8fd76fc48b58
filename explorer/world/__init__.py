"""The world: floor plans, their rasterised ground truth, the plan generator, physics and sensor.

- :mod:`explorer.world.floorplan`: HouseExpo plans, loading and validation;
- :mod:`explorer.world.raster`: the ground-truth occupancy grid of a plan;
- :mod:`explorer.world.generator`: seeded procedural houses in HouseExpo format;
- :mod:`explorer.world.physics`: the pymunk world, the robot body and the depth camera.
"""

from explorer.world.floorplan import FloorPlan, Plan, load_plan, parse_plan, plan_to_json
from explorer.world.gridmap import GridPlan, load_grid_source, load_ros_map
from explorer.world.physics import World, wrap_angle
from explorer.world.raster import GroundTruth, rasterize

__all__ = [
    "FloorPlan",
    "GridPlan",
    "Plan",
    "load_grid_source",
    "load_ros_map",
    "GroundTruth",
    "World",
    "load_plan",
    "parse_plan",
    "plan_to_json",
    "rasterize",
    "wrap_angle",
]
