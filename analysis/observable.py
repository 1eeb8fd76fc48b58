"""Observable coverage of a log (issue 24, 4): the observable set of the log's plan
(:func:`explorer.observable.observable_free`, where the definition and its sampling are
documented) cached per plan, and a log's ``coverage_observable``.

Logs of record schema 2.2 on carry the value in their run summary (the rollout computes it at
the end of the run, on the final map); for older logs it is computed here from the last
decision step's map (for a capped run a lower bound). The whole observable set is computed once
per (plan sha256, grid, radius, range) and kept in memory and in ``CACHE/observable/KEY.npy``
when a cache folder is given.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from explorer.observable import RAYS, coverage_observable, observable_free

__all__ = [
    "RAYS",
    "coverage_observable",
    "log_coverage_observable",
    "observable_for_log",
    "observable_free",
]

_MEMORY: dict[str, np.ndarray] = {}


def observable_for_log(start: Any, *, cache_dir: Path | None = None) -> np.ndarray:
    """The observable set of a log's plan (:func:`observable_free`), cached by the plan's
    sha256 and the parameters it depends on."""
    from analysis.realised import truth_of
    from explorer.config import RunConfig

    config = RunConfig.from_dict(dict(start.config))
    m = config.mapping
    params = {
        "plan": hashlib.sha256(str(start.plan_json).encode()).hexdigest(),
        "resolution_m": m.resolution_m,
        "margin_m": m.margin_m,
        "offset_m": m.grid_offset_m,
        "radius_m": config.robot.radius_m,
        "range_m": config.sensor.max_range_m,
        "rays": RAYS,
    }
    key = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:32]
    if key in _MEMORY:
        return _MEMORY[key]
    file = cache_dir / "observable" / f"{key}.npy" if cache_dir is not None else None
    if file is not None and file.exists():
        got = np.load(file)
    else:
        got = observable_free(
            truth_of(start),
            radius_cells=config.robot.radius_m / m.resolution_m,
            range_cells=config.sensor.max_range_m / m.resolution_m,
        )
        if file is not None:
            file.parent.mkdir(parents=True, exist_ok=True)
            tmp = file.with_name(file.stem + ".tmp.npy")
            np.save(tmp, got)
            tmp.replace(file)
    _MEMORY[key] = got
    return got


def log_coverage_observable(log: Any, *, cache_dir: Path | None = None) -> float | None:
    """A log's coverage_observable: its run summary's (schema 2.2 on), else at its last
    decision step's map (the end of a finished run); None for a log without steps or without
    a plan."""
    from analysis.realised import truth_of
    from explorer.errors import InputError

    recorded = getattr(getattr(log, "summary", None), "coverage_observable", None)
    if recorded is not None:
        return float(recorded)
    if not log.steps:
        return None
    try:
        gt = truth_of(log.start)
        observable = observable_for_log(log.start, cache_dir=cache_dir)
    except InputError:
        return None
    return coverage_observable(observable, ~gt, log.steps[-1].observed)
