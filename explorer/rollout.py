"""The rollout: the one place where the environment and the planner meet.

``rollout(config)`` yields RunStart, then ScanRecord (every scan) and StepRecord (every
decision) in simulated-time order, then RunSummary. Consumers (recorder sinks, dataset
builders, analysis of a live run) iterate; the rollout knows nothing about them.
"""

from __future__ import annotations

import functools
import hashlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from explorer import registry
from explorer.branching import Branch
from explorer.config import RunConfig
from explorer.env import ExplorationEnv, PathFollower
from explorer.metrics import MapLayers
from explorer.metrics.prediction_map import decision_layers
from explorer.monitors import (
    Arrived,
    Blocked,
    Cleared,
    GoalMonitor,
    Pursuit,
    RunOver,
    Stuck,
    at_time_cap,
    scan_ranges,
    scan_record,
)
from explorer.planning.decision import Decision, decide
from explorer.planning.frontiers import detect_frontiers
from explorer.planning.phases import PhaseTimer
from explorer.records import (
    EndGame,
    FrontierSet,
    GoalEnd,
    PredictionSet,
    Record,
    RunStart,
    RunStatus,
    RunSummary,
    ScanRecord,
    StateSnapshot,
    StepRecord,
    StepTimings,
    Termination,
)
from explorer.replanning import ReplanningPolicy, policy_for
from explorer.snapshot import capture, restore, takes_snapshots
from explorer.world.floorplan import Plan, load_plan


class MapPredictor(Protocol):
    """What the PI_* metrics need from the prediction model (explorer.prediction.Predictor)."""

    def predict(
        self,
        log_odds: np.ndarray,
        observed: np.ndarray,
        centroids_ij: np.ndarray,
        *,
        seed: int,
        step: int,
        n_samples: int = 10,
    ) -> PredictionSet: ...


def metrics_for(config: RunConfig, *, with_prediction: bool) -> tuple[str, ...]:
    """Metric names every step computes: the run's own, or (score_all) every registered
    metric it can compute, in registry order."""
    if not config.score_all:
        return (config.method,)
    # The perfect predictor has no variance: PI_var1 and PI_var2 would be 0 everywhere.
    no_variance = ("PI_var1", "PI_var2") if config.prediction.source == "ground_truth" else ()
    return tuple(
        m
        for m in registry.names()
        if (with_prediction or not registry.get(m).needs_prediction) and m not in no_variance
    )


def rollout(
    config: RunConfig,
    *,
    plan: Plan | None = None,
    predictor: MapPredictor | None = None,
    should_stop: Callable[[], bool] | None = None,
    branch: Branch | None = None,
    snapshots: bool = False,
    resume: tuple[Sequence[StepRecord], int] | None = None,
) -> Iterator[Record]:
    """Explore until nothing is left, the time cap, or ``should_stop()`` returns True.

    ``branch`` (:mod:`explorer.branching`): ``config`` is the parent's; each decision and
    its pursuit use ``branch.config_at(step)`` instead, and ``branch.reseed_at(step)`` reseeds
    the streams just before it (a replicate's decision ``at_step``, and its parents' where the
    parent log is itself a branch).

    ``snapshots``: every decision's step record carries the state snapshot taken at its start
    (:mod:`explorer.snapshot`; none under the periodic replanning policy). ``resume``: a
    logged run's step records and a decision J with a snapshot (:func:`explorer.snapshot.chain`):
    start from the state at the start of decision J (``config`` is that run's) instead of
    from the start; the rollout then yields RunStart and the records from step J's on (the
    caller has the earlier ones)."""
    wall0 = time.perf_counter()
    stop = should_stop if should_stop is not None else lambda: False
    plan = plan if plan is not None else load_plan(config.env_path)
    env = ExplorationEnv(config, plan)
    if config.prediction.source == "ground_truth" and config.uses_prediction:
        from explorer.prediction.oracle import GroundTruthPredictor

        predictor = GroundTruthPredictor(env.truth.occupied)  # the perfect predictor
    with_prediction = predictor is not None
    metrics = metrics_for(config, with_prediction=with_prediction)
    start_config = config
    if branch is not None:
        start_config = branch.start_config
        declared = set(metrics)
        for c in branch.configs():
            declared |= set(metrics_for(c, with_prediction=with_prediction))
        metrics = tuple(m for m in registry.names() if m in declared)
    used = branch.configs() if branch is not None else (config,)
    for needed in {config.method, start_config.method, *(c.method for c in used)}:
        if registry.get(needed).needs_prediction and predictor is None:
            raise ValueError(f"method {needed} needs a predictor")
    inputs = {"plan_sha256": hashlib.sha256(plan.source_text.encode()).hexdigest()}
    weights_sha256 = getattr(predictor, "weights_sha256", "")
    if predictor is not None and weights_sha256:
        inputs["weights_sha256"] = str(weights_sha256)
    start = RunStart.of(
        start_config.to_dict(), plan_json=plan.source_text, geometry=env.geometry, metrics=metrics
    )
    yield replace(start, inputs=inputs)
    pc = config.planner
    status, termination, detail = RunStatus.FINISHED, Termination.COMPLETE, ""
    left = FrontierSet.empty()
    last_logged = FrontierSet.empty()  # the frontiers of the last step record written
    ended_on_step = False
    step = 0
    end_game = EndGameTracker()
    previous_end = GoalEnd.NONE
    snapshots = snapshots and all(
        takes_snapshots(c) for c in (config, *(branch.configs() if branch else ()))
    )
    if resume is not None:
        restored = restore(env, resume[0], resume[1])
        step, previous_end = restored.step, restored.previous_end
        end_game.first = dict(restored.first)
        end_game.decisions_after_99 = restored.decisions_after_99
    else:
        # Start: the footprint is already free; one full turn in place, scanning.
        env.scan()
        yield end_game.scan(scan_record(env, step), env.path_length_m)
        turn_ticks = math.ceil(
            2 * math.pi / config.robot.angular_speed_radps / config.sensor.scan_period_s
        )
        spin = 2 * math.pi / turn_ticks
        for _ in range(turn_ticks):
            if stop():
                break
            env.tick(None, spin_rad=spin)
            yield end_game.scan(scan_record(env, step), env.path_length_m)
    parent = config

    def config_at(s: int) -> RunConfig:
        return parent if branch is None else branch.config_at(s)

    def decide_step(s: int) -> Planned:
        """Decision ``s`` with its configuration (and the branch's switch just before it)."""
        cfg = config_at(s)
        key = branch.reseed_at(s) if branch is not None else None
        if key is not None:
            env.reseed(key)
        env.config = cfg
        step_metrics = (
            metrics_for(cfg, with_prediction=with_prediction) if branch is not None else metrics
        )
        return _decide(env, cfg, step_metrics, predictor, s)

    pending: Planned | None = None  # a decision a monitor already made for the next step
    scans: list[ScanRecord] = []  # scans a monitor made (the arrival's turn), to yield

    def emit(record: ScanRecord) -> None:
        scans.append(end_game.scan(record, env.path_length_m))

    while True:
        if stop():
            status, termination = RunStatus.INTERRUPTED, Termination.SIGNAL
            break
        if at_time_cap(env):
            status, termination = RunStatus.CAPPED, Termination.TIME_CAP
            detail = (
                f"simulated time reached planner.time_cap_s = {env.config.planner.time_cap_s:g} s"
            )
            break
        snapshot: StateSnapshot | None = None
        if snapshots and pending is None:  # a decision made in a pursuit has no state of its own
            snapshot = end_game.snapshot(env, step)
        elif not snapshots:
            env.world.take_motion()  # nothing keeps the physics' history: keep it bounded
        planned = pending or decide_step(step)
        pending = None
        config = config_at(step)
        pc = config.planner
        below = frontier_size_stop(planned.frontiers, config)
        if below is not None:
            status, termination = RunStatus.FINISHED, Termination.FRONTIER_SIZE
            detail = (
                f"{planned.frontiers.count} frontier(s) left total {below:.2f} m, below "
                f"planner.stop_frontier_m = {pc.stop_frontier_m:g} m"
            )
            break
        record = _step_record(env, step, planned, previous_end)
        if snapshot is not None:
            record = replace(record, snapshot=snapshot)
        yield record
        last_logged = planned.frontiers
        frontiers, decision = planned.frontiers, planned.decision
        goal = decision.goal
        if goal is None:
            ended_on_step = True
            status, termination, detail, left = _why_no_goal(env, config, frontiers)
            break
        end_game.decision(env.coverage)
        follower = PathFollower(
            decision.waypoints_xy_m,
            goal.pose.yaw_rad,
            speed_mps=config.robot.linear_speed_mps,
            turn_radps=config.robot.angular_speed_radps,
            tolerance_m=pc.goal_tolerance_m,
        )
        pursuit = Pursuit(
            env=env,
            config=config,
            planned=planned,
            follower=follower,
            goal_cells=frontiers.cells_of(goal.frontier_index),
            step=step,
            emit=emit,
            redecide=functools.partial(decide_step, step + 1),
            should_stop=stop,
            started_s=env.sim_time_s,
        )
        monitors = goal_monitors(pursuit, policy_for(config))
        ended: GoalEnd | None = None
        while ended is None:
            env.tick(follower)
            yield end_game.scan(scan_record(env, step), env.path_length_m)
            for monitor in monitors:
                ended = monitor.check(pursuit)
                yield from scans
                scans.clear()
                if ended is not None:
                    break
        previous_end, pending = ended, pursuit.replacement
        step += 1
    if status is RunStatus.INTERRUPTED:
        # Not recomputed (a stop stays prompt): the last logged state, as a reader sees it.
        left = last_logged
    elif not ended_on_step:
        left = _frontiers(env, config, excluded=None)
    # Once, at the end (not in the loop): casting from every pose near an unobserved free cell
    # costs up to seconds; an interrupted run skips it, so that a stop stays prompt.
    observable = None if status is RunStatus.INTERRUPTED else _coverage_observable(env)
    yield RunSummary(
        status=status,
        exploration_time_s=env.sim_time_s,
        coverage=float(env.coverage),
        decision_steps=step + (1 if ended_on_step else 0),
        path_length_m=env.path_length_m,
        wall_time_s=time.perf_counter() - wall0,
        termination=termination,
        termination_detail=detail,
        frontiers_left=left.count,
        frontier_cells_left=int(left.cells_ij.shape[0]),
        end_game=end_game.result(env.sim_time_s, env.path_length_m),
        coverage_observable=observable,
    )


def _coverage_observable(env: ExplorationEnv) -> float:
    """The run's coverage_observable on its final map (:mod:`explorer.observable`)."""
    from explorer.observable import run_coverage_observable

    config, cells = env.config, env.geometry.cells
    return run_coverage_observable(
        env.truth.occupied,
        env.map.observed,
        radius_cells=cells(config.robot.radius_m),
        range_cells=cells(config.sensor.max_range_m),
    )


def goal_monitors(pursuit: Pursuit, policy: ReplanningPolicy) -> tuple[GoalMonitor, ...]:
    """The pursuit's goal-ending rules in the order the rollout checks them after each tick
    (docs/method.md section 4.5; :mod:`explorer.monitors`): the first to answer ends the goal."""
    return (
        Arrived(),
        RunOver(),
        Cleared(),
        *policy.monitors(pursuit),
        Blocked(pursuit),
        Stuck(pursuit),
    )


def _frontiers(
    env: ExplorationEnv, config: RunConfig, *, excluded: np.ndarray | None
) -> FrontierSet:
    pose = env.pose
    return detect_frontiers(
        env.map.free,
        env.map.unknown,
        env.geometry.world_to_cell(pose.x_m, pose.y_m),
        min_cells=config.planner.min_frontier_cells,
        excluded=excluded,
    )


def frontier_length_m(frontiers: FrontierSet, resolution_m: float) -> float:
    """The total size of a decision's frontier groups as explore_lite measures a frontier:
    cells x resolution (docs/method.md 4.6)."""
    return float(frontiers.cells_ij.shape[0]) * resolution_m


def frontier_size_stop(frontiers: FrontierSet, config: RunConfig) -> float | None:
    """The stopping rule of ``planner.stop_frontier_m`` (docs/method.md 4.6): the frontiers'
    total size in metres when the rule ends the run at this decision, else None.

    It fires only while some frontier is left (none left is the contract's own ending) and only
    when the rule is on (> 0), so that a run without it is unchanged, and a run with it is the
    same run cut before the first decision where it fires."""
    threshold = config.planner.stop_frontier_m
    if threshold <= 0 or not frontiers.count:
        return None
    length = frontier_length_m(frontiers, config.mapping.resolution_m)
    return length if length < threshold else None


def _why_no_goal(
    env: ExplorationEnv, config: RunConfig, frontiers: FrontierSet
) -> tuple[RunStatus, Termination, str, FrontierSet]:
    """No goal this step: finished only if no frontier at all is left, else stalled."""
    if frontiers.count:
        cells = int(frontiers.cells_ij.shape[0])
        return (
            RunStatus.STALLED,
            Termination.NO_VIEWPOINT,
            f"{frontiers.count} frontier(s), {cells} cells, had no reachable viewpoint "
            "(normal and relaxed clearance, wide search)",
            frontiers,
        )
    everything = _frontiers(env, config, excluded=None)
    if everything.count:
        cells = int(everything.cells_ij.shape[0])
        return (
            RunStatus.STALLED,
            Termination.GIVEN_UP,
            f"{everything.count} frontier(s), {cells} cells, left after "
            f"{config.planner.max_goal_attempts} unsuccessful visits",
            everything,
        )
    return RunStatus.FINISHED, Termination.COMPLETE, "no frontier left", everything


class EndGameTracker:
    """First times (and path lengths) at 90/95/99% coverage, and decisions after 99%."""

    THRESHOLDS = (0.90, 0.95, 0.99)

    def __init__(self) -> None:
        self.first: dict[float, tuple[float, float]] = {}  # threshold -> (time, path length)
        self.decisions_after_99 = 0

    def scan(self, record: ScanRecord, path_length_m: float) -> ScanRecord:
        for thr in self.THRESHOLDS:
            if thr not in self.first and record.coverage >= thr:
                self.first[thr] = (record.sim_time_s, path_length_m)
        return record

    def decision(self, coverage: float) -> None:
        if coverage >= 0.99:
            self.decisions_after_99 += 1

    def snapshot(self, env: ExplorationEnv, step: int) -> StateSnapshot:
        """The state snapshot at the start of decision ``step`` (with this tracker's)."""
        return capture(env, step, first=self.first, decisions_after_99=self.decisions_after_99)

    def result(self, end_time_s: float, path_length_m: float) -> EndGame:
        def at(thr: float, k: int) -> float | None:
            return self.first[thr][k] if thr in self.first else None

        def after(thr: float, k: int, end: float) -> float | None:
            return end - self.first[thr][k] if thr in self.first else None

        return EndGame(
            time_to_90_s=at(0.90, 0),
            time_to_95_s=at(0.95, 0),
            time_to_99_s=at(0.99, 0),
            time_after_95_s=after(0.95, 0, end_time_s),
            time_after_99_s=after(0.99, 0, end_time_s),
            distance_after_95_m=after(0.95, 1, path_length_m),
            distance_after_99_m=after(0.99, 1, path_length_m),
            decisions_after_99=self.decisions_after_99,
        )


@dataclass(frozen=True)
class Planned:
    """One decision step's result: what the planner saw and chose, and how long it took."""

    frontiers: FrontierSet
    decision: Decision
    prediction: PredictionSet | None
    timings_s: StepTimings


def _decide(
    env: ExplorationEnv,
    config: RunConfig,
    metrics: Sequence[str],
    predictor: MapPredictor | None,
    step: int,
) -> Planned:
    """One decision step's phases, each timed under its StepTimings name: frontiers, network
    (only when a metric needs the prediction), layers, then :func:`decide`'s four (summed over
    the relaxed second plan when the normal one finds no goal)."""
    phase = PhaseTimer()
    with phase("step_s"):
        with phase("frontiers_s"):
            excluded = env.attempts >= config.planner.max_goal_attempts
            frontiers = _frontiers(env, config, excluded=excluded)
        prediction = None
        if predictor is not None and any(registry.get(m).needs_prediction for m in metrics):
            with phase("network_s"):
                prediction = _predict(env, config, predictor, frontiers, step)
        with phase("layers_s"):
            layers = decision_layers(env.map.log_odds, env.map.observed, prediction)
        decision = _plan(env, config, layers, frontiers, metrics)
    d = decision.timings_s
    timings = StepTimings(
        frontiers_s=phase.s["frontiers_s"],
        network_s=phase.get("network_s"),
        layers_s=phase.s["layers_s"],
        planning_field_s=d.planning_field_s,
        viewpoints_s=d.viewpoints_s,
        metrics_s=d.metrics_s,
        planning_path_s=d.planning_path_s,
        step_s=phase.s["step_s"],
    )
    return Planned(frontiers, decision, prediction, timings)


def _predict(
    env: ExplorationEnv,
    config: RunConfig,
    predictor: MapPredictor,
    frontiers: FrontierSet,
    step: int,
) -> PredictionSet:
    """The network phase: the predicted map around every frontier (MC dropout)."""
    return predictor.predict(
        env.map.log_odds,
        env.map.observed,
        frontiers.centroids_ij,
        seed=env.dropout_seed,
        step=step,
        n_samples=config.prediction.n_samples,
    )


def _plan(
    env: ExplorationEnv,
    config: RunConfig,
    layers: MapLayers,
    frontiers: FrontierSet,
    metrics: Sequence[str],
) -> Decision:
    """:func:`decide` on the normal clearance, then on the relaxed one if that found no goal
    while frontiers are left; the decision's timings sum both."""

    def plan(*, relaxed: bool) -> Decision:
        return decide(
            layers,
            frontiers,
            env.pose,
            env.geometry,
            config,
            metrics=metrics,
            rng=env.viewpoint_rng,
            wide_rng=env.wide_rng,
            relaxed=relaxed,
        )

    decision = plan(relaxed=False)
    if decision.goal is None and frontiers.count and config.planner.relaxed_clearance:
        # Frontiers left but no reachable viewpoint on the normally inflated map: whatever
        # the robot drove into, a less conservative clearance may get it out again.
        first = decision.timings_s
        decision = plan(relaxed=True)
        decision = replace(decision, timings_s=first + decision.timings_s)
    return decision


def _step_record(
    env: ExplorationEnv, step: int, planned: Planned, previous_end: GoalEnd
) -> StepRecord:
    decision = planned.decision
    return StepRecord(
        step=step,
        sim_time_s=env.sim_time_s,
        coverage=env.coverage,
        pose=env.pose,
        log_odds=env.map.log_odds.copy(),
        observed=env.map.observed.copy(),
        frontiers=planned.frontiers,
        viewpoints=decision.viewpoints,
        goal=decision.goal,
        path_xy_m=decision.waypoints_xy_m,
        prediction=planned.prediction,
        timings_s=planned.timings_s,
        scan_ranges_m=scan_ranges(env),
        previous_goal_end=previous_end,
        relaxed_clearance=decision.relaxed,
    )
