"""Run configuration: one frozen dataclass per component, composed into :class:`RunConfig`.

Every default is the method's (docs/method.md). Validation lives in ``__post_init__`` and raises
:class:`explorer.errors.InputError` with a message naming the field and the bad value.
A fixed set of choices is a ``Literal`` type (:data:`WallModel`, :data:`Device`): the CLI offers
its values and every construction checks them; the method stays a ``str`` checked against
:mod:`explorer.registry`, since metrics registered at run time run as methods. Change a field
with :func:`dataclasses.replace`, or by dotted name with :func:`with_values`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from explorer import registry
from explorer.errors import InputError
from explorer.paths import SHIPPED_WEIGHTS, resolve_data_path

WallModel = Literal["raster", "segment"]
"""What a sensor beam stops at (SensorConfig.wall_model)."""
Device = Literal["cpu", "cuda", "auto"]
"""Where the map predictor runs (PredictionConfig.device)."""
Replanning = Literal["at_goal", "when_shrunk", "periodic"]
"""When the planner re-decides before the goal ends (PlannerConfig.replanning;
explorer.replanning holds one class per value)."""

WALL_MODELS: tuple[str, ...] = typing.get_args(WallModel)
DEVICES: tuple[str, ...] = typing.get_args(Device)


def choices_of(kind: object) -> tuple[Any, ...] | None:
    """The allowed values of a ``Literal[...]`` field type, or None for any other type."""
    return typing.get_args(kind) if typing.get_origin(kind) is Literal else None


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The resolved field types of a dataclass (cached: every construction checks them)."""
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _choices(obj: object) -> None:
    """Every ``Literal`` field of the dataclass ``obj`` holds one of its values."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        allowed = choices_of(hints[f.name])
        value = getattr(obj, f.name)
        if allowed is not None and value not in allowed:
            raise InputError(
                f"{type(obj).__name__}.{f.name} must be one of "
                f"{', '.join(map(str, allowed))}, got {value!r}"
            )


REPLANNING_POLICIES: dict[str, tuple[str, ...]] = {
    "at_goal": (),
    "when_shrunk": (),
    "periodic": ("replan_period_s",),
}
"""PlannerConfig.replanning choices (each names a class in explorer.replanning) -> the
PlannerConfig fields only that policy reads (logged only with it, see RunConfig.to_dict)."""
assert tuple(REPLANNING_POLICIES) == typing.get_args(Replanning)


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise InputError(
                f"{type(obj).__name__}.{name} must be a positive number, got {value!r}"
            )


def _probability(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (0.0 < value < 1.0):
            raise InputError(f"{type(obj).__name__}.{name} must lie in (0, 1), got {value!r}")


MAX_RANGE_M = 100.0
"""Largest sensor range accepted: memory for the beam model and ray casting grows with it."""


@dataclass(frozen=True)
class RobotConfig:
    """The robot body and its motion limits."""

    radius_m: float = 0.2
    """Radius of the circular robot body."""
    linear_speed_mps: float = 0.5
    """Forward speed while following a path."""
    angular_speed_radps: float = 1.0
    """Turning speed (in place)."""
    physics_substeps: int = 4
    """pymunk steps per motion command (a command lasts at most one scan period)."""
    collision_slop_m: float = 0.001
    """pymunk collision slop: how far the body may sink into a wall (pymunk's own default,
    0.1 length units, would be 10 cm, half an interior wall)."""
    start_clearance_m: float = 0.2
    """The start pose keeps at least this much room between the body and every wall."""

    def __post_init__(self) -> None:
        _positive(
            self,
            "radius_m",
            "linear_speed_mps",
            "angular_speed_radps",
            "physics_substeps",
            "collision_slop_m",
        )
        if not (math.isfinite(self.start_clearance_m) and self.start_clearance_m >= 0):
            raise InputError(
                f"RobotConfig.start_clearance_m must be >= 0, got {self.start_clearance_m!r}"
            )


@dataclass(frozen=True)
class SensorConfig:
    """The depth camera, reduced to one horizontal scan line."""

    fov_rad: float = math.pi / 2
    """Horizontal field of view."""
    max_range_m: float = 5.0
    """Maximum range; farther returns are max-range (free-only) readings."""
    n_beams: int = 90
    """Beams per scan, one through the centre of each of n equal angular bins."""
    range_noise_std_m: float = 0.02
    """Standard deviation of the Gaussian range noise."""
    scan_period_s: float = 0.1
    """Simulated time between scans."""
    wall_model: WallModel = "raster"
    """What a beam stops at: ``raster`` (the ground truth's wall cells: a hit always lands in
    a cell the ground truth marks occupied, noise moves it only within that cell) or
    ``segment`` (the plan's zero-thickness edges; a noisy hit on a wall near a cell boundary
    lands on either side of it, which leaves phantom frontiers; docs/method.md section 2)."""
    log_all_scans: bool = False
    """Log the ranges of every scan (10 Hz of simulated time), not only of the decision steps'
    (``/explog/scan``, the ``/scan`` LaserScan and the Rerun recording's beams, each at its
    scan's time); about 1 KB a scan more. Changes the log, not the run."""

    def __post_init__(self) -> None:
        _choices(self)
        _positive(self, "fov_rad", "max_range_m", "n_beams", "scan_period_s")
        if self.range_noise_std_m < 0:
            raise InputError(
                f"SensorConfig.range_noise_std_m must be >= 0, got {self.range_noise_std_m!r}"
            )
        if self.fov_rad > 2 * math.pi:
            raise InputError(f"SensorConfig.fov_rad must be <= 2*pi, got {self.fov_rad!r}")
        if self.max_range_m > MAX_RANGE_M:  # the beam model's tables grow with the range
            raise InputError(
                f"SensorConfig.max_range_m must be <= {MAX_RANGE_M:g} m, got {self.max_range_m!r}"
            )


@dataclass(frozen=True)
class MappingConfig:
    """Log-odds occupancy grid with the OctoMap inverse sensor model."""

    resolution_m: float = 0.1
    """Cell side of the map and of the ground truth."""
    p_hit: float = 0.7
    """Occupancy probability of a hit: odds multiplied by p_hit/(1-p_hit)."""
    p_miss: float = 0.4
    """Occupancy probability of a pass-through: odds multiplied by p_miss/(1-p_miss)."""
    p_min: float = 0.12
    """Lower clamp of the cell probability."""
    p_max: float = 0.97
    """Upper clamp of the cell probability."""
    margin_m: float = 0.5
    """Grid border around the floor plan's bounding box."""
    grid_offset_m: float = 0.0
    """Shift of the map origin in x and y, in [0, resolution_m): the same world on a grid
    displaced by a fraction of a cell (the start pose does not depend on it, so runs at
    different offsets are paired)."""

    def __post_init__(self) -> None:
        _positive(self, "resolution_m", "margin_m")
        if not (
            isinstance(self.grid_offset_m, int | float)
            and 0.0 <= self.grid_offset_m < self.resolution_m
        ):
            raise InputError(
                "MappingConfig.grid_offset_m must lie in [0, resolution_m), "
                f"got {self.grid_offset_m!r}"
            )
        _probability(self, "p_hit", "p_miss", "p_min", "p_max")
        if not (self.p_min < self.p_miss < 0.5 < self.p_hit < self.p_max):
            raise InputError(
                "MappingConfig needs p_min < p_miss < 0.5 < p_hit < p_max, got "
                f"{self.p_min}, {self.p_miss}, {self.p_hit}, {self.p_max}"
            )

    @property
    def delta_occ(self) -> float:
        return self.p_hit / (1.0 - self.p_hit)

    @property
    def delta_free(self) -> float:
        return self.p_miss / (1.0 - self.p_miss)

    @property
    def l_hit(self) -> float:
        return math.log(self.delta_occ)

    @property
    def l_miss(self) -> float:
        return math.log(self.delta_free)

    @property
    def l_min(self) -> float:
        return math.log(self.p_min / (1.0 - self.p_min))

    @property
    def l_max(self) -> float:
        return math.log(self.p_max / (1.0 - self.p_max))


@dataclass(frozen=True)
class PlannerConfig:
    """Frontier detection, viewpoint sampling, utility and termination."""

    min_frontier_cells: int = 5
    """Frontier groups smaller than this are dropped."""
    viewpoints_per_frontier: int = 24
    """Candidate positions sampled around each frontier centroid."""
    viewpoint_max_batches: int = 4
    """A frontier none of whose candidates is kept draws another batch, up to this many.

    Without it, termination ("no frontier with a reachable viewpoint") would be a coin flip
    for frontiers in cluttered corners where few samples land in free, reachable space."""
    viewpoint_min_radius_m: float = 0.5
    """Inner radius of the sampling annulus."""
    viewpoint_max_radius_m: float = 2.5
    """Outer radius of the sampling annulus."""
    n_yaws: int = 8
    """Equally spaced yaws tried at each candidate position."""
    distance_weight_per_m: float = 0.05
    """lambda of U = I * exp(-lambda * cost)."""
    fsmi_half_window: int = 1
    """H of the uniform FSMI window."""
    time_cap_s: float = 1200.0
    """A run stops (not finished) at this simulated time."""
    goal_tolerance_m: float = 0.1
    """The goal position is reached within this distance."""
    max_goal_attempts: int = 4
    """Times a frontier may be chosen and reached without being cleared before it is given up."""
    replan_when_shrunk: bool = False
    """Alias of replanning = "when_shrunk", kept for older configurations and logs: True sets
    that policy (and then reads False; the log records it as before, see RunConfig.to_dict)."""
    sight_targets: int = 16
    """Frontier cells (spread evenly along it) a candidate must see one of to be kept."""
    stuck_window_s: float = 3.0
    """A robot with path left that moves less than stuck_distance_m over this long is stuck."""
    stuck_distance_m: float = 0.05
    """See stuck_window_s."""
    blocked_margin_cells: float = 1.0
    """A newly seen obstacle on the path blocks it only beyond robot radius + this margin from
    the robot (nearer ones are its own surroundings; they would make it replan forever)."""
    wide_search: bool = True
    """A frontier none of whose regular candidates survives gets one wider, denser search
    (wide_* below) before it is dropped."""
    wide_viewpoints_per_frontier: int = 96
    """Candidates per batch of the wide search."""
    wide_max_batches: int = 4
    """Batches of the wide search (it stops at the first batch that keeps a candidate)."""
    wide_max_radius_m: float = 4.0
    """Outer radius of the wide search's annulus (its inner radius is 0)."""
    wide_sight_targets: int = 64
    """Sight targets of the wide search."""
    relaxed_clearance: bool = True
    """When frontiers remain but none has a reachable viewpoint on the normally inflated map,
    plan once more with the clearance reduced by relaxed_clearance_m before ending the run."""
    relaxed_clearance_m: float = 0.05
    """How much less than the robot radius the relaxed plan keeps from occupied and unknown
    cell centres (0.05 m: the robot may pass a cell whose 8-neighbours are all clear)."""
    relaxed_cost_factor: float = 10.0
    """Path cost per cell, relative to a normal cell, of a cell passable only under the
    relaxed clearance: the relaxed path hugs obstacles only where it has to."""
    replanning: Replanning = "at_goal"
    """Replanning policy (docs/method.md 4.5; explorer.replanning): at_goal, the contract's,
    keeps the goal until it is reached, cleared, blocked or stuck; when_shrunk also re-decides
    once fewer than min_frontier_cells of the goal frontier are unobserved; periodic also
    re-decides every replan_period_s of simulated time while driving."""
    replan_period_s: float = 3.0
    """Simulated seconds between re-decisions while driving (replanning = periodic only)."""
    stop_frontier_m: float = 0.0
    """Stopping rule (docs/method.md 4.6): when > 0, the run ends (finished, termination
    ``frontier_size``) at the first decision whose frontier groups, measured as explore_lite
    measures a frontier (cells x resolution), total less than this many metres (and are not
    none). 0, the default and the contract's rule, ends only when no frontier is left. It is
    checked at decisions only and does not filter which frontiers are chosen."""

    def __post_init__(self) -> None:
        _positive(
            self,
            "sight_targets",
            "stuck_window_s",
            "stuck_distance_m",
            "wide_viewpoints_per_frontier",
            "wide_max_batches",
            "wide_max_radius_m",
            "wide_sight_targets",
            "relaxed_clearance_m",
            "min_frontier_cells",
            "viewpoints_per_frontier",
            "viewpoint_max_batches",
            "viewpoint_max_radius_m",
            "n_yaws",
            "time_cap_s",
            "goal_tolerance_m",
            "max_goal_attempts",
        )
        if self.viewpoint_min_radius_m < 0 or (
            self.viewpoint_min_radius_m > self.viewpoint_max_radius_m
        ):
            raise InputError(
                "PlannerConfig.viewpoint_min_radius_m must lie in [0, viewpoint_max_radius_m], "
                f"got {self.viewpoint_min_radius_m!r}"
            )
        if self.distance_weight_per_m < 0:
            raise InputError(
                "PlannerConfig.distance_weight_per_m must be >= 0, "
                f"got {self.distance_weight_per_m!r}"
            )
        if self.blocked_margin_cells < 0:
            raise InputError(
                "PlannerConfig.blocked_margin_cells must be >= 0, "
                f"got {self.blocked_margin_cells!r}"
            )
        if not self.relaxed_cost_factor >= 1.0:
            raise InputError(
                f"PlannerConfig.relaxed_cost_factor must be >= 1, got {self.relaxed_cost_factor!r}"
            )
        if self.fsmi_half_window < 0:
            raise InputError(
                f"PlannerConfig.fsmi_half_window must be >= 0, got {self.fsmi_half_window!r}"
            )
        _positive(self, "replan_period_s")
        if not self.stop_frontier_m >= 0:
            raise InputError(
                f"PlannerConfig.stop_frontier_m must be >= 0, got {self.stop_frontier_m!r}"
            )
        _choices(self)  # replanning is one of the policies
        if self.replan_when_shrunk:
            if self.replanning not in ("at_goal", "when_shrunk"):
                raise InputError(
                    "PlannerConfig.replan_when_shrunk (an alias of replanning = when_shrunk) "
                    f"contradicts replanning = {self.replanning!r}; set only replanning"
                )
            # The alias is consumed, so that replace(replanning=...) later is not overruled.
            object.__setattr__(self, "replanning", "when_shrunk")
            object.__setattr__(self, "replan_when_shrunk", False)


PredictionSource = Literal["network", "ground_truth"]
"""What fills the predicted areas (PredictionConfig.source); the first is the default."""
PREDICTION_SOURCES: tuple[str, ...] = typing.get_args(PredictionSource)


PredictionModel = Literal["cpu", "fast"]
"""Named map-prediction configuration (PredictionConfig.model); the first is the default."""
PREDICTION_MODEL_NAMES: tuple[str, ...] = typing.get_args(PredictionModel)


DECODER_BLOCKS = 5
"""Decoder blocks of the map predictor (explorer.prediction.model.UNet)."""


@dataclass(frozen=True)
class PredictionModelSpec:
    """What a named prediction model fixes (datasets/models/MODEL_CARD.md describes each)."""

    weights_path: str
    """Its weights file (relative to the project root, as logged)."""
    n_samples: int
    """Its n_s, MC-dropout passes per frontier."""
    mc_dropout_blocks: int
    """Decoder blocks, counted from the last, that keep MC dropout (DECODER_BLOCKS: all)."""


PREDICTION_MODELS: dict[str, PredictionModelSpec] = {
    "cpu": PredictionModelSpec(SHIPPED_WEIGHTS, 10, DECODER_BLOCKS),
    "fast": PredictionModelSpec(SHIPPED_WEIGHTS, 4, 1),
}
"""``cpu`` is the default and fixes nothing: its values are the fields' defaults and may be
set (calibration at other n_s, other weights files). ``fast`` is chosen from measurements
(datasets/models/MODEL_CARD.md, section fast): the cpu weights with MC dropout in the last
decoder block only and n_s = 4; it fixes all three fields."""
assert tuple(PREDICTION_MODELS) == PREDICTION_MODEL_NAMES
_FIXED_BY_MODEL = ("weights_path", "n_samples", "mc_dropout_blocks")


def _same_weights(a: str, b: str) -> bool:
    return a == b or resolve_data_path(a) == resolve_data_path(b)


def model_conflict(model: str, name: str, value: Any) -> InputError | None:
    """The error for ``prediction.NAME = value`` set beside ``prediction.model = model``, or
    None where the model fixes nothing or the value is the one it fixes."""
    if model == PREDICTION_MODEL_NAMES[0] or name not in _FIXED_BY_MODEL:
        return None
    fixed = getattr(PREDICTION_MODELS[model], name)
    same = _same_weights(str(value), fixed) if name == "weights_path" else value == fixed
    if same:
        return None
    return InputError(
        f"prediction.model={model} fixes prediction.{name} to {fixed}, got {value!r}: leave "
        f"prediction.{name} out, or use prediction.model=cpu to set it"
    )


@dataclass(frozen=True)
class PredictionConfig:
    """Neural map prediction used by the PI_* metrics."""

    weights_path: str = SHIPPED_WEIGHTS
    """safetensors weights of the map predictor (default: the shipped model, found in the
    project from any folder; its card sits beside it)."""
    n_samples: int = 10
    """n_s, MC-dropout passes per frontier."""
    device: Device = "cpu"
    """torch device: cpu, cuda, or auto."""
    source: PredictionSource = "network"
    """What fills the predicted areas: ``network`` (the weights above, MC dropout) or
    ``ground_truth`` (the perfect predictor: the true occupancy, variance 0; PI_var1 and
    PI_var2 are refused with it, and a method that uses no prediction, without score_all,
    is refused too, since the setting would change nothing)."""
    model: PredictionModel = "cpu"
    """Named configuration of the predictor: ``cpu`` (weights_path, n_samples and
    mc_dropout_blocks as set, by default the shipped network with MC dropout in every decoder
    block, n_s = 10) or ``fast`` (the same weights, MC dropout in the last decoder block only,
    n_s = 4: about a third of cpu's network time; it fixes those three fields and refuses
    other values of them). Not logged at its default (cpu)."""
    mc_dropout_blocks: int = DECODER_BLOCKS
    """Decoder blocks, counted from the last, that keep MC dropout at inference (5: all, the
    paper's); the earlier ones run once per frontier at dropout's expectation. Not logged at
    its default."""

    def __post_init__(self) -> None:
        _choices(self)
        _positive(self, "n_samples")
        if not (
            isinstance(self.mc_dropout_blocks, int)
            and 1 <= self.mc_dropout_blocks <= DECODER_BLOCKS
        ):
            raise InputError(
                f"PredictionConfig.mc_dropout_blocks must be 1 to {DECODER_BLOCKS}, "
                f"got {self.mc_dropout_blocks!r}"
            )
        if self.model != PREDICTION_MODEL_NAMES[0]:
            spec = PREDICTION_MODELS[self.model]
            # The fields' defaults read as unset (replaced by the model's values); an explicit
            # other value is refused by with_values, which knows what was given.
            for name in _FIXED_BY_MODEL:
                if getattr(self, name) == getattr(_CPU_DEFAULTS, name):
                    object.__setattr__(self, name, getattr(spec, name))
                error = model_conflict(self.model, name, getattr(self, name))
                if error is not None:
                    raise error


_CPU_DEFAULTS = PREDICTION_MODELS["cpu"]


@dataclass(frozen=True)
class RunConfig:
    """Everything that determines a run. Same RunConfig, same log."""

    env_path: str
    """HouseExpo-format JSON floor plan."""
    method: str = "I_m"
    """Metric that chooses the goal: I_n, I_v, I_m, PI_v, PI_var1, PI_var2, PI_m, or one
    added with explorer.registry.register."""
    seed: int = 0
    """Run seed; every random stream derives from it through SeedSequence."""
    score_all: bool = False
    """Score every viewpoint with every metric the run can compute (goal follows method)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    prediction: PredictionConfig = field(default_factory=PredictionConfig)

    def __post_init__(self) -> None:
        for part in (self.robot, self.sensor, self.mapping, self.planner, self.prediction):
            _choices(part)  # also the Literal fields of a component that checks none itself
        if self.method not in registry.names():
            choices = ", ".join(registry.names())
            raise InputError(f"unknown method {self.method!r}; choose one of {choices}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"RunConfig.seed must be a non-negative integer, got {self.seed!r}")
        if self.prediction.source == "ground_truth":
            if self.method in ("PI_var1", "PI_var2"):
                raise InputError(
                    f"prediction.source=ground_truth has zero variance everywhere, so "
                    f"{self.method} would be 0 at every viewpoint; use PI_v or PI_m"
                )
            if not registry.get(self.method).needs_prediction and not self.score_all:
                raise InputError(
                    f"prediction.source=ground_truth changes nothing for {self.method}, which "
                    "uses no prediction; drop the setting (or pass --score-all)"
                )
        from explorer.validation import validate_config  # finite values, bounds, memory

        validate_config(self)

    @property
    def uses_prediction(self) -> bool:
        """Whether the run needs the prediction model (its method, or score_all)."""
        return registry.get(self.method).needs_prediction or self.score_all

    @property
    def uses_network(self) -> bool:
        """Whether the run loads the prediction network (prediction used, from the network
        rather than the ground truth)."""
        return self.uses_prediction and self.prediction.source == "network"

    def to_dict(self) -> dict[str, Any]:
        """The resolved configuration as logged and hashed (config_sha256).

        The replanning fields keep the form logs had before them, so that existing logs,
        their hashes and sweep resume keys stay valid: when_shrunk is written as
        ``replan_when_shrunk = true``; ``replanning`` and a policy's own fields
        (REPLANNING_POLICIES) appear only for the policies added after (periodic).
        ``prediction.source``, ``prediction.model`` and ``prediction.mc_dropout_blocks`` are
        left out at their defaults (``network``, ``cpu``, 5) for the same reason, and so are
        ``sensor.log_all_scans`` (``false``) and ``planner.stop_frontier_m`` (0);
        :meth:`from_dict` restores the defaults where they are missing.
        """
        out = dataclasses.asdict(self)
        planner = out["planner"]
        policy = planner.pop("replanning")
        own = {
            name: planner.pop(name) for fields in REPLANNING_POLICIES.values() for name in fields
        }
        planner["replan_when_shrunk"] = policy == "when_shrunk"
        if policy not in ("at_goal", "when_shrunk"):
            planner["replanning"] = policy
            planner.update({name: own[name] for name in REPLANNING_POLICIES[policy]})
        if out["prediction"].get("source") == PREDICTION_SOURCES[0]:
            del out["prediction"]["source"]
        if not out["sensor"]["log_all_scans"]:
            del out["sensor"]["log_all_scans"]
        if out["prediction"].get("model") == PREDICTION_MODEL_NAMES[0]:
            del out["prediction"]["model"]
        if out["prediction"].get("mc_dropout_blocks") == DECODER_BLOCKS:
            del out["prediction"]["mc_dropout_blocks"]
        if planner["stop_frontier_m"] == 0.0:
            del planner["stop_frontier_m"]
        return out

    @staticmethod
    def from_dict(data: Mapping[str, Any], *, base: RunConfig | None = None) -> RunConfig:
        """A RunConfig from a (possibly partial) nested dict, e.g. a TOML file or a log's.

        Fields missing from ``data`` keep ``base``'s values (the defaults if None). An unknown
        name, or a component given as a scalar, is an InputError naming it.
        """
        values: dict[str, Any] = {}

        def walk(prefix: str, node: Mapping[str, Any]) -> None:
            for key, value in node.items():
                name = f"{prefix}{key}"
                if isinstance(value, Mapping):
                    walk(name + ".", value)
                else:
                    values[name] = value

        walk("", data)
        if base is None:
            if "env_path" not in values:
                raise InputError("the configuration names no env_path (the floor plan)")
            base = RunConfig(env_path=str(values["env_path"]))
        return with_values(base, values)


def config_fields(cls: type = RunConfig, prefix: str = "") -> dict[str, Any]:
    """Every settable leaf field by dotted name (``planner.distance_weight_per_m``) -> its type
    (``int``, ``float``, ``bool``, ``str`` or a ``Literal[...]`` of the allowed values)."""
    hints = _hints(cls)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            out.update(config_fields(kind, f"{prefix}{f.name}."))  # type: ignore[arg-type]
        else:
            out[prefix + f.name] = kind
    return out


def unknown_field(name: str) -> InputError:
    """The error for a configuration field name that RunConfig does not have."""
    return InputError(
        f"unknown configuration field {name!r}; fields are named like "
        "planner.distance_weight_per_m (see explog run --help)"
    )


def with_values(config: RunConfig, values: Mapping[str, Any]) -> RunConfig:
    """``config`` with fields replaced by dotted name; validation runs on the result.

    The one place where overrides meet a configuration: a TOML file, a log's configuration,
    the flags of ``explog run`` and a sweep's ``--grid`` all end here (text is first made a
    value by :func:`explog.overrides.parse_value`, with tyro's own parsers). An unknown name,
    or a value of the wrong type (an int for a float field is fine; a ``Literal`` field takes
    one of its values), is an InputError that names it.
    """
    known = config_fields()
    unknown = [name for name in values if name not in known]
    if unknown:
        raise unknown_field(unknown[0])
    values = _model_values(config, values)
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for name, value in values.items():
        value = _typed(name, known[name], value)
        head, _, rest = name.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    for head, fields in nested.items():
        top[head] = dataclasses.replace(getattr(config, head), **fields)
    return dataclasses.replace(config, **top)


def _model_values(config: RunConfig, values: Mapping[str, Any]) -> Mapping[str, Any]:
    """``values`` checked against the prediction model they (or ``config``) name.

    A field the model fixes, given explicitly with another value, is refused (even the cpu
    default: ``--prediction.model fast --prediction.n-samples 10`` is a conflict). Switching
    back to ``cpu`` resets the fields the previous model fixed, unless they are given.
    """
    old = config.prediction.model
    new = values.get("prediction.model", old)
    if not isinstance(new, str) or new not in PREDICTION_MODELS:
        return values  # _typed names the bad value
    for name in _FIXED_BY_MODEL:
        if f"prediction.{name}" in values:
            error = model_conflict(new, name, values[f"prediction.{name}"])
            if error is not None:
                raise error
    if new == old or old == PREDICTION_MODEL_NAMES[0]:
        return values
    defaults = PredictionConfig()
    resets = {
        f"prediction.{name}": getattr(defaults, name)
        for name in _FIXED_BY_MODEL
        if f"prediction.{name}" not in values
    }
    return {**values, **resets}


def _typed(name: str, kind: Any, value: Any) -> Any:
    """``value`` as a ``kind`` (an int is a valid float); anything else is an InputError."""
    allowed = choices_of(kind)
    if allowed is not None:
        if any(value == a and type(value) is type(a) for a in allowed):
            return value
        raise InputError(f"{name} takes one of {', '.join(map(str, allowed))}, got {value!r}")
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, kind) and not (kind is not bool and isinstance(value, bool)):
        return value
    raise InputError(f"{name} takes a {kind.__name__}, got {value!r}")
