"""The information metrics (docs/method.md section 5): beam functions and viewpoint scoring.

- :mod:`explorer.metrics.scoring`: the public API (beam-level functions, :class:`MapLayers`,
  :class:`BeamModel`, :func:`evaluate_positions`);
- :mod:`explorer.metrics.kernels`: the compiled (numba) kernels behind it;
- :mod:`explorer.metrics.reference`: a plain numpy reference the kernels are tested against;
- :mod:`explorer.metrics.prediction_map`: the merged prediction map the PI_* metrics read.

The metric list itself (names, what each needs, display names) is :mod:`explorer.registry`,
which imports no numba.
"""

from explorer.metrics.scoring import (
    METRICS,
    BeamModel,
    Evaluation,
    MapLayers,
    RayPlan,
    evaluate_positions,
    evaluate_positions_counted,
    kl_term,
    ray_plan,
    uniform_fsmi_beam,
    variance_beam,
    volumetric_beam,
)

__all__ = [
    "METRICS",
    "BeamModel",
    "Evaluation",
    "MapLayers",
    "RayPlan",
    "evaluate_positions",
    "evaluate_positions_counted",
    "kl_term",
    "ray_plan",
    "uniform_fsmi_beam",
    "variance_beam",
    "volumetric_beam",
]
