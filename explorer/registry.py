"""The metric registry: one entry per information metric (docs/method.md section 5); no numba.

Config validation, the CLI, the kernels, the recorder and analysis all read this list, so that
adding a metric is one :class:`MetricSpec` here (or a :func:`register` call) plus its kernel.
The seven shipped metrics are computed by the fused compiled pass of
:mod:`explorer.metrics.kernels` (``kernel_slot``); a metric registered at run time supplies its
own per-beam kernel (see :func:`register`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any


class BeamMap(StrEnum):
    """The map a metric's beams are cast in."""

    NONE = "none"
    """No beams (I_n: every viewpoint is worth 1)."""
    CURRENT = "current"
    """The occupancy map as observed."""
    PREDICTION = "prediction"
    """The occupancy map with unknown cells of predicted areas replaced by the prediction."""


@dataclass(frozen=True)
class MetricSpec:
    """What the rest of the project needs to know about one metric."""

    name: str
    """Identifier used in configs, logs and tables (e.g. ``PI_m``)."""
    display_name: str
    """The paper's notation, for figures and viewers (mathtext, e.g. ``$PI_m$``)."""
    needs_prediction: bool
    """Whether the metric reads the network's prediction (mean or variance)."""
    beam_map: BeamMap
    """Where its beams are cast."""
    stops_at_first_occupied: bool
    """Volumetric-style beams end at (and count) the first occupied cell; FSMI beams do not."""
    kernel_slot: int | None = None
    """Row of the fused compiled kernel's output (shipped metrics); None for I_n and for
    metrics with their own ``beam_kernel``."""
    beam_kernel: Callable[..., Any] | None = None
    """A numba-compiled ``f(feat, idx, n) -> float`` over the first n cells ``idx`` of a beam
    (flat cell indices; ``feat`` the per-cell feature table of
    :mod:`explorer.metrics.kernels`), for metrics outside the fused pass."""
    unit: str = "1"
    """Unit of the metric's values, for plot names (e.g. ``nats``)."""


_SHIPPED = (
    MetricSpec("I_n", "$I_n$", False, BeamMap.NONE, False, None),
    MetricSpec("I_v", "$I_v$", False, BeamMap.CURRENT, True, 0, unit="cells"),
    MetricSpec("I_m", "$I_m$", False, BeamMap.CURRENT, False, 4, unit="nats"),
    MetricSpec("PI_v", "$PI_v$", True, BeamMap.PREDICTION, True, 1, unit="cells"),
    MetricSpec("PI_var1", "$PI_{var1}$", True, BeamMap.CURRENT, True, 2, unit="variance sum"),
    MetricSpec("PI_var2", "$PI_{var2}$", True, BeamMap.PREDICTION, True, 3, unit="variance sum"),
    MetricSpec("PI_m", "$PI_m$", True, BeamMap.PREDICTION, False, 5, unit="nats"),
)

SHIPPED_METRICS: tuple[str, ...] = tuple(m.name for m in _SHIPPED)
"""The seven metrics of the paper, in its order."""

_REGISTRY: dict[str, MetricSpec] = {m.name: m for m in _SHIPPED}


def names() -> tuple[str, ...]:
    """Every registered metric, shipped ones first, in registration order."""
    return tuple(_REGISTRY)


def get(name: str) -> MetricSpec:
    """The entry of ``name``; ``KeyError`` naming the choices if there is none."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown metric {name!r}; choose one of {', '.join(_REGISTRY)}") from None


def prediction_metrics() -> tuple[str, ...]:
    """Registered metrics that need the network's prediction."""
    return tuple(m.name for m in _REGISTRY.values() if m.needs_prediction)


def display_name(name: str) -> str:
    """The paper's notation for ``name``, or ``name`` itself for an unregistered one."""
    spec = _REGISTRY.get(name)
    return spec.display_name if spec is not None else name


def register(spec: MetricSpec) -> None:
    """Add a metric at run time; replaces no shipped entry.

    It brings its own ``beam_kernel`` (and no ``kernel_slot``) and casts beams
    (``beam_map`` CURRENT or PREDICTION). Then ``RunConfig(method=spec.name)`` runs with it, and
    ``score_all`` runs compute it too; analysis recomputes it where it is registered as well.
    """
    if spec.name in SHIPPED_METRICS:
        raise ValueError(f"{spec.name} is a shipped metric and cannot be replaced")
    if spec.beam_kernel is None or spec.kernel_slot is not None:
        raise ValueError("a registered metric brings its own beam_kernel and no kernel_slot")
    if spec.beam_map is BeamMap.NONE:
        raise ValueError(f"{spec.name}: a metric with a beam_kernel casts beams (beam_map)")
    _REGISTRY[spec.name] = spec


def unregister(name: str) -> None:
    """Remove a metric added with :func:`register`."""
    if name in SHIPPED_METRICS:
        raise ValueError(f"{name} is a shipped metric")
    _REGISTRY.pop(name, None)
