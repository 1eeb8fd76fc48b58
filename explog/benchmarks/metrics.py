"""The metrics benchmark behind ``explog bench`` (section "metrics"): plain functions.

:func:`run_metrics_bench` scores every candidate viewpoint of one fixed mid-exploration state
with I_v and with I_m (and all seven metrics in one pass, on a stand-in prediction), first with
the compiled kernels of :mod:`explorer.metrics`, then with the numpy reference of
:mod:`explorer.metrics.reference` in the same process on the same state; it refuses to report
a speed-up unless both give the same values.

A *cell visit* is one cell listed by :func:`explorer.mapping.raycast.traverse` after the
sensor's own cell, on a traced ray, summed over traced rays. Traversal always runs to full range
(or the map
edge), also for beams that end early at an occupied cell, so visits measure the work done. The
compiled path traces one circle of rays per position (360 for the default camera); casting
every yaw's beams separately, as the reference does, visits twice as many cells.

The state is a real one: the first decision step with at least 10 frontiers of an I_v run
on the large evaluation house (:func:`_bench_state`).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from explorer.metrics import (
    METRICS,
    BeamModel,
    Evaluation,
    MapLayers,
    evaluate_positions_counted,
)
from explorer.metrics.reference import evaluate_positions_ref


@dataclass(frozen=True, eq=False)
class BenchState:
    """A fixed decision step: the map and every candidate position to score."""

    log_odds: np.ndarray  # (H, W) float32, 0 = unknown prior
    observed: np.ndarray  # (H, W) bool
    positions_uv: np.ndarray  # (P, 2) float64 cell coordinates, 24 per frontier
    n_frontiers: int
    source: str  # one line saying where the state comes from


@dataclass(frozen=True)
class MetricTiming:
    """One line of the benchmark: a set of metrics scored over every viewpoint."""

    label: str
    metrics: tuple[str, ...]
    compiled_s: float  # best of the repeats, circle rays reused for every yaw
    no_reuse_s: float  # best of the repeats, compiled, every yaw's beams cast separately
    reference_s: float  # numpy reference, one run
    cell_visits: int  # of the reused path (see module doc)
    no_reuse_cell_visits: int
    max_abs_diff: float  # compiled vs reference, over every metric and viewpoint

    @property
    def visits_per_s(self) -> float:
        return self.cell_visits / self.compiled_s

    @property
    def speedup(self) -> float:
        return self.reference_s / self.compiled_s


@dataclass(frozen=True)
class MetricsBenchResult:
    source: str
    map_shape: tuple[int, int]
    n_frontiers: int
    n_positions: int
    n_yaws: int
    rays_per_position: int
    reused: bool
    repeats: int
    first_call_s: float  # first compiled call: numba compile or cache load
    rows: tuple[MetricTiming, ...]


BENCH_ENV = "datasets/environments/env3.json"
"""The large multi-room evaluation house; I_v seed 0 reaches 11 frontiers at step 16."""


@functools.lru_cache(maxsize=1)
def _bench_state(env_path: str = BENCH_ENV, method: str = "I_v", seed: int = 0) -> BenchState:
    """The fixed state: the first decision step with >= 10 frontiers of a real run.

    The candidate positions are exactly the viewpoints that step kept (24 sampled per
    frontier, filtered for free space, clearance, reachability and sight of the frontier).
    """
    from explorer.config import RunConfig
    from explorer.records import RunStart, StepRecord
    from explorer.rollout import rollout

    config = RunConfig(env_path=env_path, method=method, seed=seed)
    geometry = None
    for record in rollout(config):
        if isinstance(record, RunStart):
            geometry = record.geometry
        if isinstance(record, StepRecord) and record.frontiers.count >= 10:
            break
    else:
        raise ValueError(f"{env_path} {method} seed {seed} never reaches 10 frontiers")
    assert geometry is not None
    xy = record.viewpoints.xy_m
    positions_uv = geometry.world_to_uv_array(xy)
    return BenchState(
        log_odds=record.log_odds,
        observed=record.observed,
        positions_uv=positions_uv,
        n_frontiers=record.frontiers.count,
        source=f"{env_path}, {method} seed {seed}, step {record.step} "
        f"({record.frontiers.count} frontiers, {record.viewpoints.count} kept viewpoints)",
    )


def _stand_in_prediction(state: BenchState) -> tuple[np.ndarray, np.ndarray]:
    """Random prediction in unknown cells (timing only): pred_prob, pred_var (H, W) float64."""
    rng = np.random.default_rng(np.random.SeedSequence(7))
    prob = MapLayers.from_map(state.log_odds, state.observed).prob
    unknown = ~state.observed
    pred_prob = np.where(unknown, rng.uniform(0.02, 0.98, prob.shape), prob)
    pred_var = np.where(unknown, rng.uniform(0.0, 0.1, prob.shape), 0.0)
    return pred_prob, pred_var


def _best_time(func: Callable[[], Evaluation], repeats: int) -> tuple[float, Evaluation]:
    """Fastest of ``repeats`` calls (at least one), and the last result."""
    best = float("inf")
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        result = func()
        best = min(best, time.perf_counter() - start)
    return best, result


def run_metrics_bench(
    *, repeats: int = 5, state: BenchState | None = None, model: BeamModel | None = None
) -> MetricsBenchResult:
    """Time the compiled metrics against the numpy reference; raises if their values differ."""
    state = _bench_state() if state is None else state
    model = BeamModel() if model is None else model
    if state.n_frontiers < 10:
        raise RuntimeError(f"bench state has {state.n_frontiers} frontiers, needs >= 10")
    pred_prob, pred_var = _stand_in_prediction(state)
    layers = MapLayers.from_map(state.log_odds, state.observed, pred_prob, pred_var)
    positions = state.positions_uv
    start = time.perf_counter()
    first = evaluate_positions_counted(layers, positions, METRICS, model)
    first_call_s = time.perf_counter() - start
    evaluate_positions_counted(layers, positions, METRICS, model, reuse=False)
    rows = []
    for label, metrics in (("I_v", ("I_v",)), ("I_m", ("I_m",)), ("all 7", METRICS)):
        call = functools.partial(evaluate_positions_counted, layers, positions, metrics, model)
        fast_s, fast = _best_time(call, repeats)
        plain_s, plain = _best_time(functools.partial(call, reuse=False), repeats)
        start = time.perf_counter()
        reference = evaluate_positions_ref(layers, positions, metrics, model)
        reference_s = time.perf_counter() - start
        diff = 0.0
        for name in metrics:
            for other in (reference[name], plain.values[name]):
                got = fast.values[name]
                if not np.allclose(got, other, rtol=1e-9, atol=1e-9):
                    raise RuntimeError(f"compiled and reference {name} differ on the bench state")
                diff = max(diff, float(np.max(np.abs(got - other), initial=0.0)))
        rows.append(
            MetricTiming(
                label=label,
                metrics=tuple(metrics),
                compiled_s=fast_s,
                no_reuse_s=plain_s,
                reference_s=reference_s,
                cell_visits=fast.cell_visits,
                no_reuse_cell_visits=plain.cell_visits,
                max_abs_diff=diff,
            )
        )
    return MetricsBenchResult(
        source=state.source,
        map_shape=(int(state.log_odds.shape[0]), int(state.log_odds.shape[1])),
        n_frontiers=state.n_frontiers,
        n_positions=int(positions.shape[0]),
        n_yaws=model.n_yaws,
        rays_per_position=first.rays_traced // max(1, positions.shape[0]),
        reused=first.reused,
        repeats=repeats,
        first_call_s=first_call_s,
        rows=tuple(rows),
    )


def format_metrics_bench(result: MetricsBenchResult) -> str:
    """The block ``explog bench`` prints for the metrics section."""
    viewpoints = result.n_positions * result.n_yaws
    rays = f"{result.rays_per_position} rays per position"
    rays += " (one circle, reused for every yaw)" if result.reused else " (every yaw on its own)"
    lines = [
        f"state: {result.source}",
        f"  map {result.map_shape[0]}x{result.map_shape[1]} cells, {result.n_frontiers} "
        f"frontiers, {result.n_positions} positions x {result.n_yaws} yaws = {viewpoints} "
        f"viewpoints, {rays}",
        f"  numba kernels, serial (one core); first call {result.first_call_s:.2f} s "
        f"(compile or cache load); compiled times best of {result.repeats}, reference one run",
        f"  {'metrics':<8}{'compiled s':>12}{'cell visits':>13}{'Mvisits/s':>11}"
        f"{'no-reuse s':>12}{'numpy ref s':>13}{'speed-up':>10}{'max|diff|':>11}",
    ]
    for row in result.rows:
        lines.append(
            f"  {row.label:<8}{row.compiled_s:>12.4f}{row.cell_visits:>13,}"
            f"{row.visits_per_s / 1e6:>11.1f}{row.no_reuse_s:>12.4f}{row.reference_s:>13.3f}"
            f"{row.speedup:>9.1f}x{row.max_abs_diff:>11.1e}"
        )
    by_label = {row.label: row for row in result.rows}
    fsmi_ok = by_label["I_m"].visits_per_s >= 50e6
    fsmi_fast = by_label["I_m"].visits_per_s >= 200e6
    ratio_ok = all(by_label[m].speedup >= 10.0 for m in ("I_v", "I_m"))
    lines += [
        "  cell visit: a cell listed by the traversal after the sensor's cell on a traced ray "
        "(traversal runs to full range); 'all 7' uses a random stand-in prediction",
        f"  targets: I_m >= 50 M visits/s {'met' if fsmi_ok else 'MISSED'}, "
        f">= 200 M visits/s {'met' if fsmi_fast else 'MISSED'}; "
        f">= 10x the numpy reference for I_v and I_m {'met' if ratio_ok else 'MISSED'}",
    ]
    return "\n".join(lines)
