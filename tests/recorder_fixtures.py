"""Synthetic but realistic run records for the recorder tests (until a real rollout is used).

The map grows around a drifting robot with log-odds built from the mapping's own hit/miss
increments and clamps (so values repeat as in a real map), a few observed cells sit at exactly
0, frontiers are cells on the boundary of the observed area, every viewpoint carries all seven
metric values, and prediction patches are 80 x 80 float32.
"""

from __future__ import annotations

import json
import math

import numpy as np

from explorer.config import MappingConfig, RunConfig
from explorer.mapping.grid import GridGeometry
from explorer.records import (
    FrontierSet,
    Goal,
    Pose2D,
    PredictionSet,
    Record,
    RunStart,
    RunStatus,
    RunSummary,
    ScanRecord,
    StepRecord,
    StepTimings,
    ViewpointSet,
)
from explorer.registry import SHIPPED_METRICS as METHODS
from recorder.codec import kept_cells

PLAN = {
    "id": "synthetic",
    "room_num": 2,
    "bbox": {"min": [0.0, 0.0], "max": [12.0, 9.0]},
    "room_category": {"bedroom": [[0.0, 0.0, 6.0, 9.0]], "kitchen": [[6.0, 0.0, 12.0, 9.0]]},
    "verts": [[0.0, 0.0], [12.0, 0.0], [12.0, 9.0], [0.0, 9.0]],
}
GEOMETRY = GridGeometry(origin_x_m=-0.5, origin_y_m=-0.5, resolution_m=0.1, height=100, width=130)


def _map(rng: np.random.Generator, center_ij: np.ndarray, radius: float, mapping: MappingConfig):
    h, w = GEOMETRY.shape
    ii, jj = np.mgrid[0:h, 0:w]
    dist = np.hypot(ii - center_ij[0], jj - center_ij[1])
    observed = dist < radius
    misses = np.minimum((radius - dist) // 6 + 1, 12)
    log_odds = np.maximum(misses * mapping.l_miss, mapping.l_min)
    walls = (ii % 37 == 0) | (jj % 41 == 0)
    log_odds = np.where(walls, np.minimum(misses * mapping.l_hit, mapping.l_max), log_odds)
    log_odds = np.where(observed, log_odds, 0.0).astype(np.float32)
    zeros = observed & (rng.random(observed.shape) < 0.002)
    log_odds[zeros] = 0.0  # observed cells whose updates cancelled exactly
    return log_odds, observed


def _frontiers(rng: np.random.Generator, observed: np.ndarray) -> FrontierSet:
    inner = observed.copy()
    inner[1:-1, 1:-1] &= observed[:-2, 1:-1] & observed[2:, 1:-1]
    inner[1:-1, 1:-1] &= observed[1:-1, :-2] & observed[1:-1, 2:]
    boundary = np.argwhere(observed & ~inner).astype(np.int32)
    if len(boundary) == 0:
        return FrontierSet.empty()
    angle = np.arctan2(*(boundary - boundary.mean(axis=0)).T)
    order = np.argsort(angle, kind="stable")
    cells = boundary[order]
    n_groups = int(rng.integers(3, 8))
    cuts = np.sort(rng.choice(np.arange(5, len(cells) - 5), n_groups - 1, replace=False))
    offsets = np.concatenate([[0], cuts, [len(cells)]]).astype(np.int64)
    centroids = np.array(
        [cells[offsets[f] : offsets[f + 1]].mean(axis=0) for f in range(n_groups)], np.float64
    )
    return FrontierSet(
        cells_ij=np.ascontiguousarray(cells), offsets=offsets, centroids_ij=centroids
    )


def _viewpoints(rng: np.random.Generator, frontiers: FrontierSet) -> ViewpointSet:
    xy, owner = [], []
    for f in range(frontiers.count):
        kept = int(rng.integers(4, 25))
        cx, cy = GEOMETRY.cell_center_m(*frontiers.centroids_ij[f])
        r = rng.uniform(0.5, 2.5, kept)
        a = rng.uniform(0, 2 * math.pi, kept)
        xy.append(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
        owner.append(np.full(kept, f, np.int32))
    xy_m = np.concatenate(xy) if xy else np.zeros((0, 2))
    v = len(xy_m)
    values = {
        "I_n": np.ones(v),
        "I_v": rng.integers(0, 400, v).astype(np.float64),
        "I_m": rng.gamma(2.0, 10.0, v),
        "PI_v": rng.integers(0, 600, v).astype(np.float64),
        "PI_var1": rng.gamma(1.0, 3.0, v),
        "PI_var2": np.where(rng.random(v) < 0.2, 0.0, rng.gamma(1.0, 3.0, v)),
        "PI_m": rng.gamma(2.0, 12.0, v),
    }
    assert tuple(values) == METHODS
    yaws = {m: rng.integers(0, 8, v).astype(np.int8) for m in METHODS}
    return ViewpointSet(
        xy_m=xy_m,
        frontier_index=np.concatenate(owner) if owner else np.zeros(0, np.int32),
        values=values,
        yaw_index=yaws,
    )


def make_run(
    seed: int = 0,
    *,
    n_steps: int = 6,
    scans_per_step: int = 5,
    prediction: bool = True,
    status: RunStatus = RunStatus.FINISHED,
    timing_seed: int | None = None,
) -> list[Record]:
    """Records of one synthetic run. Same seed, same records, except the timings, which come
    from ``timing_seed`` (default: fresh entropy, as a real wall clock would)."""
    rng = np.random.default_rng(seed)
    clock = np.random.default_rng(timing_seed)
    beams = np.random.default_rng(seed + 10_000)  # own stream: the other data stay as they were
    config = RunConfig(env_path="synthetic.json", method="I_m", seed=seed, score_all=True)
    mapping = config.mapping
    start = RunStart.of(
        config.to_dict(),
        plan_json=json.dumps(PLAN, indent=1),
        geometry=GEOMETRY,
        metrics=METHODS,
    )
    records: list[Record] = [start]
    t, x, y, yaw, path_len = 0.0, 3.0, 3.0, 0.0, 0.0
    coverage = 0.0
    for k in range(n_steps):
        for _ in range(scans_per_step if k else 0):
            t = round(t + 0.1, 10)
            dx, dy = rng.normal(0, 0.05, 2)
            x, y, yaw = x + dx, y + dy, float(rng.uniform(-math.pi, math.pi))
            path_len += math.hypot(dx, dy)
            coverage = min(1.0, coverage + float(rng.uniform(0, 0.01)))
            records.append(
                ScanRecord(sim_time_s=t, step=k - 1, pose=Pose2D(x, y, yaw), coverage=coverage)
            )
        center = np.array(GEOMETRY.world_to_cell(x, y), np.float64)
        log_odds, observed = _map(rng, center, 12.0 + 30.0 * k / n_steps, mapping)
        last = k == n_steps - 1
        frontiers = FrontierSet.empty() if last else _frontiers(rng, observed)
        vps = ViewpointSet.empty() if last else _viewpoints(rng, frontiers)
        goal = None
        path = np.zeros((0, 2))
        if vps.count:
            best = int(np.argmax(vps.values["I_m"]))
            gx, gy = vps.xy_m[best]
            cost = float(math.hypot(gx - x, gy - y) * 1.3)
            info = float(vps.values["I_m"][best])
            goal = Goal(
                frontier_index=int(vps.frontier_index[best]),
                viewpoint_index=best,
                pose=Pose2D(
                    float(gx), float(gy), 2 * math.pi * int(vps.yaw_index["I_m"][best]) / 8
                ),
                information=info,
                path_cost_m=cost,
                utility=info * math.exp(-0.05 * cost),
            )
            n = int(rng.integers(2, 12))
            path = np.column_stack([np.linspace(x, gx, n), np.linspace(y, gy, n)])
        pred = None
        if prediction and frontiers.count:
            f = frontiers.count
            offsets = (np.rint(frontiers.centroids_ij) - 40).astype(np.int32)
            mean = rng.random((f, 80, 80), dtype=np.float32)
            var = (mean * (1 - mean) * rng.random((f, 80, 80), dtype=np.float32)).astype(np.float32)
            pred = PredictionSet(offsets_ij=offsets, mean=mean, variance=var)
        ranges = beams.uniform(0.1, 5.0, 90)
        ranges[beams.random(90) < 0.2] = np.nan  # no return
        timings = StepTimings(
            frontiers_s=float(clock.gamma(2, 0.002)),
            metrics_s=float(clock.gamma(2, 0.05)),
        )
        records.append(
            StepRecord(
                step=k,
                sim_time_s=t,
                coverage=coverage,
                pose=Pose2D(x, y, yaw),
                log_odds=log_odds,
                observed=observed,
                frontiers=frontiers,
                viewpoints=vps,
                goal=goal,
                path_xy_m=path,
                prediction=pred,
                timings_s=timings,
                scan_ranges_m=ranges,
            )
        )
    records.append(
        RunSummary(
            status=status,
            exploration_time_s=t,
            coverage=coverage,
            decision_steps=n_steps,
            path_length_m=path_len,
            wall_time_s=float(clock.uniform(1, 2)),
        )
    )
    return records


def assert_steps_equal(a: StepRecord, b: StepRecord, *, timings: bool = True) -> None:
    """Bit-for-bit equality of two StepRecords (arrays: dtype, shape and bytes)."""

    def same(x: np.ndarray, y: np.ndarray) -> None:
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()

    assert (a.step, a.pose) == (b.step, b.pose)
    assert _bits(a.sim_time_s) == _bits(b.sim_time_s) and _bits(a.coverage) == _bits(b.coverage)
    same(a.log_odds, b.log_odds)
    same(a.observed, b.observed)
    for name in ("cells_ij", "offsets", "centroids_ij"):
        same(getattr(a.frontiers, name), getattr(b.frontiers, name))
    same(a.viewpoints.xy_m, b.viewpoints.xy_m)
    same(a.viewpoints.frontier_index, b.viewpoints.frontier_index)
    assert list(a.viewpoints.values) == list(b.viewpoints.values)
    assert list(a.viewpoints.yaw_index) == list(b.viewpoints.yaw_index)
    for m in a.viewpoints.values:
        same(a.viewpoints.values[m], b.viewpoints.values[m])
    for m in a.viewpoints.yaw_index:
        same(a.viewpoints.yaw_index[m], b.viewpoints.yaw_index[m])
    assert a.goal == b.goal
    same(a.path_xy_m, b.path_xy_m)
    assert (a.prediction is None) == (b.prediction is None)
    if a.prediction is not None and b.prediction is not None:
        same(a.prediction.offsets_ij, b.prediction.offsets_ij)
        # The log keeps the cells the prediction map reads (unknown, inside the map) bit for
        # bit and reads the others back as NaN.
        area = a.prediction.mean.shape[-1]
        kept = kept_cells(a.prediction.offsets_ij, area, a.observed)
        for name in ("mean", "variance"):
            x, y = getattr(a.prediction, name), getattr(b.prediction, name)
            assert x.dtype == y.dtype and x.shape == y.shape
            same(x[kept], y[kept])
            rest_x, rest_y = x[~kept], y[~kept]
            assert (
                rest_x.tobytes() == rest_y.tobytes()
                or np.isnan(rest_x).all()
                or (np.isnan(rest_y).all())
            )
    assert (a.scan_ranges_m is None) == (b.scan_ranges_m is None)
    if a.scan_ranges_m is not None and b.scan_ranges_m is not None:
        same(a.scan_ranges_m, b.scan_ranges_m)
    if timings:
        assert a.timings_s == b.timings_s


def _bits(x: float) -> bytes:
    return np.float64(x).tobytes()
