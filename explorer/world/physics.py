"""The physical world: pymunk static walls, the circular robot body and the depth camera.

The camera is reduced to one horizontal scan line of n beams; each beam stops at the
rasterised walls (:mod:`explorer.world.sensing`, the default) or is a pymunk segment query
against the walls (the robot's own shape is filtered out). Range noise comes from the
generator handed in, never from a global RNG.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from explorer.config import RobotConfig, SensorConfig
from explorer.mapping.grid import GridGeometry
from explorer.mapping.raycast import beam_angles
from explorer.records import Pose2D
from explorer.world.sensing import raster_ranges

_WALLS = 0b01
_ROBOT = 0b10


@dataclass(frozen=True)
class Scan:
    """One depth scan in the world frame."""

    origin_x_m: float
    origin_y_m: float
    angles_rad: np.ndarray  # (n,) float64 world-frame beam directions
    ranges_m: np.ndarray  # (n,) float64 measured range (noisy), max range where no hit
    hits: np.ndarray  # (n,) bool, False = nothing within max range


class World:
    """pymunk space with the floor plan's walls and the robot; owns the true robot pose."""

    def __init__(
        self,
        segments_m: np.ndarray,
        *,
        robot: RobotConfig,
        sensor: SensorConfig,
        start: Pose2D,
        noise_rng: np.random.Generator,
        raster_walls: tuple[np.ndarray, GridGeometry] | None = None,
    ) -> None:
        """``segments_m`` is (N, 4) float64 x1, y1, x2, y2 of every wall segment.

        ``raster_walls`` (the ground truth's (H, W) bool occupied cells and their grid) is
        what the beams stop at when ``sensor.wall_model`` is ``raster``; motion always
        collides with the segments.
        """
        self.robot_config = robot
        self.sensor = sensor
        self._noise_rng = noise_rng
        if sensor.wall_model == "raster" and raster_walls is None:
            raise ValueError("wall_model 'raster' needs raster_walls")
        self._raster = raster_walls if sensor.wall_model == "raster" else None
        self.space = pymunk.Space()
        self.space.collision_slop = robot.collision_slop_m
        for x1, y1, x2, y2 in np.asarray(segments_m, np.float64):
            wall = pymunk.Segment(self.space.static_body, (x1, y1), (x2, y2), 0.0)
            wall.filter = pymunk.ShapeFilter(categories=_WALLS)
            wall.friction = 0.0
            self.space.add(wall)
        # Infinite moment: contacts never spin the body; yaw is integrated by the controller.
        self.body = pymunk.Body(1.0, float("inf"))
        self.body.position = (start.x_m, start.y_m)
        shape = pymunk.Circle(self.body, robot.radius_m)
        shape.filter = pymunk.ShapeFilter(categories=_ROBOT, mask=_WALLS)
        shape.friction = 0.0
        self.space.add(self.body, shape)
        self.yaw_rad = float(start.yaw_rad)
        self._query_filter = pymunk.ShapeFilter(mask=_WALLS)
        self._query_info = pymunk._chipmunk_cffi.ffi.new("cpSegmentQueryInfo *")
        self.motion: list[tuple[float, float, float, float]] = []
        """Every :meth:`advance` call's arguments since the last :meth:`take_motion`: what a
        state snapshot stores of the physics (replaying them rebuilds the space exactly)."""

    def reseed_noise(self, rng: np.random.Generator) -> None:
        """Draw the range noise from ``rng`` from now on (a branch's replicate)."""
        self._noise_rng = rng

    @property
    def pose(self) -> Pose2D:
        x, y = self.body.position
        return Pose2D(float(x), float(y), self.yaw_rad)

    def take_motion(self) -> np.ndarray:
        """(N, 4) float64: the advance calls since the last take (and forget them)."""
        out = np.array(self.motion, np.float64).reshape(-1, 4)
        self.motion.clear()
        return out

    def replay(self, motion: np.ndarray) -> None:
        """Repeat logged advance calls (a restored snapshot): the same pymunk calls with the
        same arguments on a space built the same way give the same contacts, body and yaw."""
        for vx, vy, omega, dt in np.asarray(motion, np.float64).tolist():
            self.advance(vx, vy, omega, dt)

    def advance(self, vx_mps: float, vy_mps: float, omega_radps: float, dt_s: float) -> None:
        """Move for dt seconds with the given world-frame velocity and turn rate."""
        self.motion.append((float(vx_mps), float(vy_mps), float(omega_radps), float(dt_s)))
        n = self.robot_config.physics_substeps
        h = dt_s / n
        # Commanded once per call: within the call the contact solver owns the velocity, so
        # a robot driving into a wall is stopped instead of being pushed into it every substep.
        self.body.velocity = (vx_mps, vy_mps)
        for _ in range(n):
            self.space.step(h)
        self.body.velocity = (0.0, 0.0)
        self.yaw_rad = wrap_angle(self.yaw_rad + omega_radps * dt_s)

    def scan(self, *, direct: bool = True) -> Scan:
        """One scan from the robot centre with Gaussian range noise.

        ``direct`` calls chipmunk's segment query through pymunk's cffi handle with one
        reused result struct, skipping the Python wrapper objects pymunk builds per beam (the
        same C call and the same numbers: a test compares both bit for bit); ``False`` goes
        through ``Space.segment_query_first``.
        """
        s = self.sensor
        x, y = self.body.position
        angles = beam_angles(self.yaw_rad, s.fov_rad, s.n_beams)
        if self._raster is not None:
            return self._raster_scan(float(x), float(y), angles)
        ranges = np.full(s.n_beams, s.max_range_m)
        hits = np.zeros(s.n_beams, bool)
        if direct:
            query = pymunk._chipmunk_cffi.lib.cpSpaceSegmentQueryFirst
            null = pymunk._chipmunk_cffi.ffi.NULL
            info = self._query_info
            space = self.space._space
            start = (x, y)
            for k, a in enumerate(angles):
                end = (x + s.max_range_m * math.cos(a), y + s.max_range_m * math.sin(a))
                if query(space, start, end, 0.0, self._query_filter, info) != null:
                    ranges[k] = info.alpha * s.max_range_m
                    hits[k] = True
        else:
            for k, a in enumerate(angles):
                end = (x + s.max_range_m * math.cos(a), y + s.max_range_m * math.sin(a))
                found = self.space.segment_query_first((x, y), end, 0.0, self._query_filter)
                if found is not None:
                    ranges[k] = found.alpha * s.max_range_m
                    hits[k] = True
        # Noise is drawn for every beam so the stream does not depend on what was hit.
        noise = self._noise_rng.normal(0.0, s.range_noise_std_m, s.n_beams)
        noisy = np.clip(ranges + noise, 0.0, s.max_range_m)
        ranges = np.where(hits, noisy, s.max_range_m)
        hits = hits & (noisy < s.max_range_m)
        return Scan(float(x), float(y), angles, ranges, hits)

    def _raster_scan(self, x: float, y: float, angles: np.ndarray) -> Scan:
        """Beams against the rasterised walls; a hit stays inside the wall cell it entered.

        The true range is where the beam enters the first occupied ground-truth cell; the
        noisy range is clamped to the part of the beam inside that cell, so a hit marks a cell
        the ground truth marks occupied and no beam passes through a wall cell. Noise draws
        are made for every beam, so the stream does not depend on the map.
        """
        assert self._raster is not None
        occupied, g = self._raster
        s = self.sensor
        res = g.resolution_m
        u, v = g.world_to_cell_uv(x, y)
        span = raster_ranges(occupied, u, v, angles, s.max_range_m / res) * res  # (n, 2) m
        hits = np.isfinite(span[:, 0])
        true = np.where(hits, span[:, 0], s.max_range_m)
        noise = self._noise_rng.normal(0.0, s.range_noise_std_m, s.n_beams)
        noisy = np.clip(true + noise, 0.0, s.max_range_m)
        # A wall within range is a hit whatever the noise: a noisy "no return" would mark the
        # wall cell free, up to the maximum range.
        # 1e-4 of a cell inside the entry and exit faces (the middle of a corner clipped
        # thinner than that): the mapper's end cell is this cell.
        with np.errstate(invalid="ignore"):  # inf - inf where nothing was hit
            inset = np.minimum(1e-4 * res, np.maximum(span[:, 1] - span[:, 0], 0.0) / 2)
            inner = np.clip(noisy, span[:, 0] + inset, span[:, 1] - inset)
        ranges = np.where(hits, inner, s.max_range_m)
        return Scan(x, y, angles, ranges, hits)


def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
