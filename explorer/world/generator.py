"""Seeded procedural floor plans in the HouseExpo format (docs/method.md section 2).

A footprint (rectangle, L or U shape) is cut into rooms by binary space partitioning, optionally
around a corridor; rooms are joined by doors 0.9-1.2 m wide; walls are 0.1 m thick. The free
space (room interiors plus door openings) is drawn on a 0.05 m lattice and its boundary traced
into ONE outer polygon, so interior walls become thin notches and doors become gaps, as in
HouseExpo.

Why the doors form a spanning tree of the rooms: one simple polygon has no holes, and by
planar duality the walls left after cutting doors stay attached to the outer wall exactly when
the cut wall pieces form no cycle in the room graph. A door sits strictly inside the wall
shared by two rooms (at least 0.25 m from either end), so both stubs stay attached; every
room is reachable through doors and no wall becomes an island. Same seed, same plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from explorer.errors import InputError
from explorer.world.floorplan import plan_to_json

UNIT_M = 0.05
"""Lattice step: every wall centre line and door edge lies on a multiple of this."""
WALL_UNITS = 2
"""Wall thickness in lattice units (0.1 m)."""
DOOR_MIN_UNITS, DOOR_MAX_UNITS = 18, 24
"""Door opening width range (0.9-1.2 m, drawn in 0.1 m steps)."""
JAMB_UNITS = 6
"""Distance (0.3 m) from a door edge to the end of its wall: both wall stubs stay attached."""
OFFSET_M = 0.05
"""World x/y of lattice line 0, so the polygon starts at (0.1, 0.1) like HouseExpo plans."""

KINDS = ("small", "medium", "corridor", "large", "nonrect")
"""Layout families; ``kind=None`` draws one at random."""
_KIND_P = (0.15, 0.35, 0.2, 0.1, 0.2)

# kind -> (long side range m, short side range m, room count range, min room side m)
_KIND_PARAMS: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[int, int], float]] = {
    "small": ((8.0, 10.0), (8.0, 10.0), (3, 4), 2.4),
    "medium": ((10.0, 16.0), (10.0, 16.0), (4, 8), 2.6),
    "corridor": ((14.0, 22.0), (9.0, 13.0), (6, 12), 2.6),
    "large": ((18.0, 25.0), (18.0, 25.0), (8, 12), 2.8),
    "nonrect": ((12.0, 20.0), (12.0, 20.0), (5, 9), 2.6),
}
_MIN_ROOM_SIDE_UNITS = 40
"""No room is narrower than 2.0 m, whatever sizes the caller fixes."""


@dataclass(frozen=True)
class Room:
    """A room as the rectangle of its wall centre lines, in metres."""

    name: str
    x0_m: float
    y0_m: float
    x1_m: float
    y1_m: float


@dataclass(frozen=True)
class Door:
    """A door opening through the wall between rooms ``room_a`` and ``room_b``."""

    room_a: int
    room_b: int
    x0_m: float
    y0_m: float
    x1_m: float
    y1_m: float
    """Opening rectangle (wall thickness x door width) in metres."""
    width_m: float


@dataclass(frozen=True, eq=False)
class Layout:
    """A generated plan with the structure the JSON format does not keep."""

    plan_id: str
    kind: str
    width_m: float
    """Footprint extent along x (wall centre lines)."""
    height_m: float
    """Footprint extent along y."""
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...]
    verts: np.ndarray
    """(N, 2) float64 outer polygon, clockwise like HouseExpo, not closed."""

    def to_plan_dict(self) -> dict[str, Any]:
        """The HouseExpo-format dict of this layout."""
        cats: dict[str, list[list[float]]] = {}
        for r in self.rooms:
            cats.setdefault(r.name, []).append([r.x0_m, r.y0_m, r.x1_m, r.y1_m])
        lo, hi = self.verts.min(axis=0), self.verts.max(axis=0)
        return {
            "verts": [[float(x), float(y)] for x, y in self.verts],
            "id": self.plan_id,
            "room_category": cats,
            "room_num": len(self.rooms),
            "bbox": {"min": [float(lo[0]), float(lo[1])], "max": [float(hi[0]), float(hi[1])]},
        }


Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 in lattice units (wall centre lines)
Wall = tuple[int, int, int, int, int, int]  # room a, room b, axis, coordinate, start, end


def _units(m: float) -> int:
    # Even units keep wall centre lines on a 0.1 m grid, which reads well in the JSON.
    return 2 * round(m / (2 * UNIT_M))


def _footprint(rng: np.random.Generator, kind: str, w: int, h: int) -> list[Rect]:
    """Rectangular pieces whose union is the footprint; their shared edges become walls."""
    shape = "rect"
    if kind == "nonrect":
        shape = "L" if rng.random() < 0.6 else "U"
    elif kind == "medium" and rng.random() < 0.3:
        shape = "L"
    if shape == "L":
        a = _units(rng.uniform(0.3, 0.5) * w * UNIT_M)
        b = _units(rng.uniform(0.3, 0.5) * h * UNIT_M)
        return [(0, 0, w, h - b), (0, h - b, w - a, h)]
    if shape == "U":
        a1 = _units(rng.uniform(0.25, 0.38) * w * UNIT_M)
        a2 = _units(rng.uniform(0.62, 0.75) * w * UNIT_M)
        b = _units(rng.uniform(0.3, 0.45) * h * UNIT_M)
        return [(0, 0, w, h - b), (0, h - b, a1, h), (a2, h - b, w, h)]
    return [(0, 0, w, h)]


def _corridor_pieces(rng: np.random.Generator, w: int, h: int) -> tuple[list[Rect], int]:
    """A corridor along x (w >= h) with room strips on both sides; returns (pieces, index)."""
    c = _units(rng.uniform(1.3, 1.8))
    yc0 = _units(rng.uniform(0.42, 0.58) * h * UNIT_M - c * UNIT_M / 2)
    xs = 0
    pieces: list[Rect] = []
    if rng.random() < 0.5:
        xs = _units(rng.uniform(3.5, 5.0))
        pieces.append((0, 0, xs, h))  # an end hall across the full depth
    pieces += [(xs, 0, w, yc0), (xs, yc0 + c, w, h)]
    pieces.append((xs, yc0, w, yc0 + c))
    return pieces, len(pieces) - 1


def _split(rng: np.random.Generator, r: Rect, min_side: int) -> tuple[Rect, Rect] | None:
    x0, y0, x1, y1 = r
    w, h = x1 - x0, y1 - y0
    axes = [0, 1] if w > 1.25 * h else [1, 0] if h > 1.25 * w else list(rng.permutation(2))
    for axis in axes:
        length = w if axis == 0 else h
        lo = max(min_side, math.ceil(0.3 * length))
        hi = min(length - min_side, math.floor(0.7 * length))
        if lo > hi:
            continue
        cut = 2 * (int(rng.integers(lo, hi + 1)) // 2)
        if cut < min_side or length - cut < min_side:
            continue
        if axis == 0:
            return (x0, y0, x0 + cut, y1), (x0 + cut, y0, x1, y1)
        return (x0, y0, x1, y0 + cut), (x0, y0 + cut, x1, y1)
    return None


def _bsp(
    rng: np.random.Generator, pieces: list[Rect], fixed: set[int], target: int, min_side: int
) -> list[Rect]:
    """Split the largest splittable rooms (area-weighted) until there are ``target``."""
    rooms = list(pieces)
    blocked = set(fixed)
    while len(rooms) < target:
        cand = [k for k in range(len(rooms)) if k not in blocked]
        if not cand:
            break
        area = np.array([(rooms[k][2] - rooms[k][0]) * (rooms[k][3] - rooms[k][1]) for k in cand])
        k = cand[int(rng.choice(len(cand), p=area / area.sum()))]
        parts = _split(rng, rooms[k], min_side)
        if parts is None:
            blocked.add(k)
            continue
        rooms[k] = parts[0]
        rooms.append(parts[1])
    return rooms


def _shared_walls(rooms: list[Rect], min_len: int) -> list[Wall]:
    """(a, b, axis, wall coordinate, start, end) for room pairs sharing >= min_len of wall.

    axis 0: a vertical wall at x = coordinate spanning y in [start, end]; axis 1: horizontal.
    """
    out: list[Wall] = []
    for a in range(len(rooms)):
        for b in range(a + 1, len(rooms)):
            ra, rb = rooms[a], rooms[b]
            for axis in (0, 1):
                lo_a, hi_a = ra[axis], ra[axis + 2]
                lo_b, hi_b = rb[axis], rb[axis + 2]
                if hi_a == lo_b or hi_b == lo_a:
                    s = max(ra[1 - axis], rb[1 - axis])
                    e = min(ra[3 - axis], rb[3 - axis])
                    if e - s >= min_len:
                        out.append((a, b, axis, hi_a if hi_a == lo_b else lo_a, s, e))
    return out


def _spanning_tree(
    rng: np.random.Generator, n: int, walls: list[Wall], hubs: set[int]
) -> list[int] | None:
    """Kruskal on random weights, preferring doors into hubs (corridor, largest room)."""
    weight = rng.random(len(walls)) + np.array(
        [0.0 if (w[0] in hubs or w[1] in hubs) else 0.6 for w in walls]
    )
    parent = list(range(n))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    chosen = []
    for k in np.argsort(weight, kind="stable"):
        ra, rb = find(walls[k][0]), find(walls[k][1])
        if ra != rb:
            parent[ra] = rb
            chosen.append(int(k))
    return chosen if len(chosen) == n - 1 else None


def trace_boundary(free: np.ndarray) -> np.ndarray:
    """(N, 2) int64 vertices (x = col, y = row lattice lines) of the boundary of ``free``.

    ``free`` is a (rows, cols) bool pixel mask. The boundary is walked with the free side on
    the left (counter-clockwise) and collinear runs merged. Raises RuntimeError unless the
    free pixels form one region without holes and without pixels meeting only at a corner,
    i.e. unless the boundary is one simple polygon.
    """
    p = np.pad(free, 1)
    a, b = p[:, :-1], p[:, 1:]
    r, c = np.nonzero(a & ~b)  # free on the west: edge goes +y at x = c+1
    e1 = np.stack([c + 1, r, c + 1, r + 1], 1)
    r, c = np.nonzero(~a & b)
    e2 = np.stack([c + 1, r + 1, c + 1, r], 1)
    a, b = p[:-1, :], p[1:, :]
    r, c = np.nonzero(a & ~b)  # free below: edge goes -x at y = r+1
    e3 = np.stack([c + 1, r + 1, c, r + 1], 1)
    r, c = np.nonzero(~a & b)
    e4 = np.stack([c, r + 1, c + 1, r + 1], 1)
    edges = np.concatenate([e1, e2, e3, e4]).astype(np.int64)
    if len(edges) == 0:
        raise RuntimeError("no free pixel to trace")
    stride = p.shape[1] + 1
    start_key = edges[:, 1] * stride + edges[:, 0]
    if len(np.unique(start_key)) != len(start_key):
        raise RuntimeError("free pixels meet at a corner only: the outline is not simple")
    nxt = dict(zip(start_key.tolist(), range(len(edges)), strict=True))
    end_key = (edges[:, 3] * stride + edges[:, 2]).tolist()
    order = [0]
    k = nxt[end_key[0]]
    while k != 0:
        order.append(k)
        k = nxt[end_key[k]]
    if len(order) != len(edges):
        raise RuntimeError("free space has several components or a hole: not one polygon")
    e = edges[order]
    d = e[:, 2:] - e[:, :2]
    turn = np.any(d != np.roll(d, 1, axis=0), axis=1)
    return e[turn, :2] - 1  # undo the padding


def _name_rooms(rooms: list[Rect], corridor: int | None) -> list[str]:
    area = [(r[2] - r[0]) * (r[3] - r[1]) for r in rooms]
    ranked = [k for k in np.argsort(area, kind="stable")[::-1].tolist() if k != corridor]
    names = ["Bedroom"] * len(rooms)
    if corridor is not None:
        names[corridor] = "Corridor"
    for pos, k in enumerate(ranked):
        if pos == 0:
            names[k] = "Living_Room"
        elif pos == 1:
            names[k] = "Kitchen"
        elif pos == len(ranked) - 1 and len(ranked) >= 4:
            names[k] = "Bathroom"
        elif pos == len(ranked) - 2 and len(ranked) >= 7:
            names[k] = "Toilet"
    return names


def _check_args(
    kind: str | None, width_m: float | None, height_m: float | None, n: int | None
) -> None:
    if kind is not None and kind not in KINDS:
        raise InputError(f"unknown plan kind {kind!r}; choose one of {', '.join(KINDS)}")
    for name, v in (("width_m", width_m), ("height_m", height_m)):
        if v is not None and not (math.isfinite(v) and 8.0 <= v <= 25.0):
            raise InputError(f"{name} must lie in [8, 25] m, got {v!r}")
    if n is not None and not (3 <= n <= 12):
        raise InputError(f"n_rooms must lie in [3, 12], got {n!r}")


def generate_layout(
    seed: int,
    *,
    kind: str | None = None,
    width_m: float | None = None,
    height_m: float | None = None,
    n_rooms: int | None = None,
) -> Layout:
    """A random house of the given kind (None: drawn from the seed). Same arguments, same
    layout. Footprint sides lie in [8, 25] m and room counts in [3, 12]; sizes and room count
    may be fixed with the keyword arguments (the room count is a target that a footprint too
    small for it may not reach)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    _check_args(kind, width_m, height_m, n_rooms)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x6E6]))
    kind = kind if kind is not None else KINDS[int(rng.choice(len(KINDS), p=_KIND_P))]
    long_range, short_range, (n_lo, n_hi), min_side_m = _KIND_PARAMS[kind]
    along_x = kind in ("corridor", "large")  # built with the corridor along x, then rotated
    for _attempt in range(100):
        if width_m is None or height_m is None:
            a_m, b_m = rng.uniform(*long_range), rng.uniform(*short_range)
            transpose = bool(rng.random() < 0.5)
            fw_m, fh_m = (b_m, a_m) if transpose else (a_m, b_m)
            fw_m = width_m if width_m is not None else fw_m
            fh_m = height_m if height_m is not None else fh_m
        else:
            fw_m, fh_m = width_m, height_m
        fw, fh = _units(fw_m), _units(fh_m)  # final footprint in lattice units
        transpose = fw < fh if along_x else bool(rng.random() < 0.5)
        w, h = (fh, fw) if transpose else (fw, fh)  # build frame
        target = n_rooms if n_rooms is not None else int(rng.integers(n_lo, n_hi + 1))
        corridor: int | None = None
        if along_x:
            pieces, corridor = _corridor_pieces(rng, w, h)
        else:
            pieces = _footprint(rng, kind, w, h)
        fixed = {corridor} if corridor is not None else set()
        rooms = _bsp(rng, pieces, fixed, max(target, len(pieces)), _units(min_side_m))
        short = min(min(r[2] - r[0], r[3] - r[1]) for k, r in enumerate(rooms) if k != corridor)
        if not 3 <= len(rooms) <= 12 or short < _MIN_ROOM_SIDE_UNITS:
            continue
        flip_x, flip_y = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
        rooms = [_transform(r, w, h, flip_x, flip_y, transpose) for r in rooms]
        walls = _shared_walls(rooms, DOOR_MIN_UNITS + 2 * JAMB_UNITS)
        area = [(r[2] - r[0]) * (r[3] - r[1]) for r in rooms]
        hubs = {corridor if corridor is not None else int(np.argmax(area))}
        tree = _spanning_tree(rng, len(rooms), walls, hubs)
        if tree is None:
            continue
        return _assemble(rng, seed, kind, fw, fh, rooms, walls, tree, corridor)
    raise InputError(
        f"no {kind} layout fits {width_m or 'random'} x {height_m or 'random'} m with "
        f"{n_rooms or 'random'} rooms (seed {seed}); choose larger sizes or fewer rooms"
    )


def _transform(r: Rect, w: int, h: int, fx: bool, fy: bool, tr: bool) -> Rect:
    x0, y0, x1, y1 = r
    if fx:
        x0, x1 = w - x1, w - x0
    if fy:
        y0, y1 = h - y1, h - y0
    return (y0, x0, y1, x1) if tr else (x0, y0, x1, y1)


def _assemble(
    rng: np.random.Generator,
    seed: int,
    kind: str,
    w: int,
    h: int,
    rooms: list[Rect],
    walls: list[Wall],
    tree: list[int],
    corridor: int | None,
) -> Layout:
    half = WALL_UNITS // 2
    free = np.zeros((h, w), dtype=bool)  # pixel (row, col) covers [col, col+1] x [row, row+1]
    for x0, y0, x1, y1 in rooms:
        free[y0 + half : y1 - half, x0 + half : x1 - half] = True
    doors = []
    for k in sorted(tree):
        a, b, axis, at, s, e = walls[k]
        room = e - s - 2 * JAMB_UNITS  # where the opening may lie, >= DOOR_MIN_UNITS
        width = min(2 * int(rng.integers(DOOR_MIN_UNITS // 2, DOOR_MAX_UNITS // 2 + 1)), room)
        d0 = s + JAMB_UNITS + 2 * int(rng.integers(0, (room - width) // 2 + 1))
        d1 = d0 + width
        if axis == 0:
            free[d0:d1, at - half : at + half] = True
            box = (at - half, d0, at + half, d1)
        else:
            free[at - half : at + half, d0:d1] = True
            box = (d0, at - half, d1, at + half)
        bx0, by0, bx1, by1 = (_m(v) for v in box)
        doors.append(Door(a, b, bx0, by0, bx1, by1, round(width * UNIT_M, 2)))
    verts_units = trace_boundary(free)[::-1]  # clockwise, like HouseExpo
    verts = np.round(OFFSET_M + verts_units * UNIT_M, 2).astype(np.float64)
    names = _name_rooms(rooms, corridor)
    return Layout(
        plan_id=f"gen-{seed}",
        kind=kind,
        width_m=round(w * UNIT_M, 2),
        height_m=round(h * UNIT_M, 2),
        rooms=tuple(
            Room(n, _m(r[0]), _m(r[1]), _m(r[2]), _m(r[3]))
            for n, r in zip(names, rooms, strict=True)
        ),
        doors=tuple(doors),
        verts=verts,
    )


def _m(units: int) -> float:
    return round(OFFSET_M + units * UNIT_M, 2)


def generate_plan(
    seed: int,
    *,
    kind: str | None = None,
    width_m: float | None = None,
    height_m: float | None = None,
    n_rooms: int | None = None,
) -> dict[str, Any]:
    """HouseExpo-format dict (``id`` = ``gen-<seed>``) of :func:`generate_layout`."""
    layout = generate_layout(seed, kind=kind, width_m=width_m, height_m=height_m, n_rooms=n_rooms)
    return layout.to_plan_dict()


def generate_plan_json(seed: int, **kwargs: Any) -> str:
    """The plan of :func:`generate_plan` as validated HouseExpo JSON text."""
    return plan_to_json(generate_plan(seed, **kwargs))
