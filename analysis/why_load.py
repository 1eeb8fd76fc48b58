"""The second study's runs (issue 28) from its folders: which count, their times, provenance.

``ROOT/<cell>/<env>/<method>[/<settings>]/seedN/run.mcap`` (docs/results/why/run_why.sh). A
run's cell is its folder; that its logged configuration holds the cell's settings
(:attr:`analysis.why.Cell.expected`) is checked, and a run that does not is left out with the
reason. Runs are selected per cell (:func:`analysis.aggregate.select_runs`: one code version,
weights and setup per cell; interrupted and unreadable runs left out, listed). Every log is
read once more than the runs frame needs, for what the frame does not hold: its git commit
and weights sha256 (for the provenance table), and for the baseline's runs axis 6's stopping
time (:func:`stop_time`); both are cached per log content under ``CACHE/why/``.

Axis 6, the stopping rule: observable coverage (:mod:`analysis.observable`) is exact at every
decision step's map; the run stops at the first step k where it reaches 99%. Between step k-1
and step k only each scan's coverage is logged, i.e. its count of observed free cells; its
observable coverage is at least that count over step k's denominator (the denominator only
grows), so the first scan whose count over step k's denominator reaches 99% is taken: at or
after the true crossing, never after step k. A run that never reaches 99% is counted at its end
time, marked.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from analysis.aggregate import select_runs
from analysis.loading import check_cache_dir, default_cache_dir, load_runs, warn
from analysis.why import BASELINE, CELLS, ENVS, STOP, STOP_LEVEL, TIMES_SCHEMA, Cell
from explorer.errors import InputError
from explorer.io import atomic_write
from recorder.logfiles import find_logs

FACTS_VERSION = "1"
"""Bump when what :func:`log_facts` stores changes: older entries are then recomputed."""


def stop_time(
    step_times_s: np.ndarray,  # (K,) decision steps' simulated times, increasing
    step_seen: np.ndarray,  # (K,) observed free cells at each step's map
    step_denominator: np.ndarray,  # (K,) observable set united with the observed free cells
    scan_times_s: np.ndarray,  # (S,) every scan's simulated time
    scan_seen: np.ndarray,  # (S,) observed free cells after each scan
    *,
    level: float = STOP_LEVEL,
) -> float | None:
    """The simulated time the run reaches ``level`` observable coverage (module docstring);
    None if it never does."""
    cover = step_seen / np.maximum(step_denominator, 1)
    hit = np.flatnonzero(cover >= level)
    if not len(hit):
        return None
    k = int(hit[0])
    after = float(step_times_s[k - 1]) if k > 0 else -math.inf
    window = (scan_times_s > after) & (scan_times_s <= step_times_s[k])
    ok = np.flatnonzero(window & (scan_seen / max(float(step_denominator[k]), 1.0) >= level))
    return float(scan_times_s[ok[0]]) if len(ok) else float(step_times_s[k])


def _log_stop_time(log: Any, cache_dir: Path | None) -> tuple[float | None, float | None]:
    """(stop time or None, observable coverage at the last step) of one log."""
    from analysis.observable import observable_for_log
    from analysis.realised import truth_of

    if not log.steps:
        return None, None
    free = ~truth_of(log.start)
    observable = observable_for_log(log.start, cache_dir=cache_dir) & free
    seen, denominator = [], []
    for st in log.steps:
        s = st.observed & free
        seen.append(np.count_nonzero(s))
        denominator.append(np.count_nonzero(observable | s))
    n_free = int(free.sum())
    scan_t = np.array([s.sim_time_s for s in log.scans], np.float64)
    scan_seen = np.rint(np.array([s.coverage for s in log.scans], np.float64) * n_free)
    seen_a, den_a = np.array(seen, np.float64), np.array(denominator, np.float64)
    t = stop_time(
        np.array([s.sim_time_s for s in log.steps], np.float64), seen_a, den_a, scan_t, scan_seen
    )
    return t, float(seen_a[-1] / max(den_a[-1], 1.0))


def log_facts(path: Path, sha256: str, *, stop: bool, cache_dir: Path) -> dict[str, Any]:
    """What the runs frame lacks of one log: git commit, source and weights sha256 (from its
    provenance), and with ``stop`` axis 6's stop time. Cached by the log's content."""
    from analysis.provenance import recorded_facts
    from recorder import read_log

    file = cache_dir / "why" / f"v{FACTS_VERSION}" / f"{sha256}.json"
    try:
        facts: dict[str, Any] = json.loads(file.read_text())
    except (OSError, ValueError):
        facts = {}
    if facts and (not stop or "stop_time_s" in facts):
        return facts
    log = read_log(path)
    recorded = recorded_facts(log)
    facts = {
        "git_commit": str(recorded.get("git_commit", "")),
        "source_sha256": str(recorded.get("source_sha256", "")),
        "weights_sha256": str(recorded.get("weights_sha256", "")),
    }
    if stop:
        t, end_cover = _log_stop_time(log, cache_dir)
        facts["stop_time_s"] = t
        facts["coverage_observable_end"] = end_cover
    atomic_write(file, json.dumps(facts, sort_keys=True))
    return facts


AVAILABILITY_SCHEMA = {
    "cell": pl.String,
    "env": pl.String,
    "status": pl.String,  # "run" or "not run"
    "runs": pl.Int64,  # counted runs
    "detail": pl.String,  # per method counts, or why it was not run
}
PROVENANCE_SCHEMA = {
    "cell": pl.String,
    "env": pl.String,
    "method": pl.String,
    "seed": pl.Int64,
    "status": pl.String,
    "used": pl.Boolean,  # counted in the results
    "log": pl.String,
    "log_sha256": pl.String,
    "git_commit": pl.String,  # from the log's provenance
    "source_sha256": pl.String,
    "weights_sha256": pl.String,  # "" for a run without the network
    "wall_time_s": pl.Float64,  # the run's wall time, from its summary record
}
EXCLUDED_SCHEMA = {
    "cell": pl.String,
    "log": pl.String,
    "env": pl.String,
    "method": pl.String,
    "seed": pl.Int64,
    "reason": pl.String,
}


@dataclass(frozen=True)
class Study:
    """The study's counted runs and what was left out."""

    root: Path
    cells: tuple[Cell, ...]
    envs: tuple[str, ...]
    times: pl.DataFrame  # analysis.why.TIMES_SCHEMA
    runs: pl.DataFrame  # counted runs (RUN_SCHEMA + cell)
    availability: pl.DataFrame  # AVAILABILITY_SCHEMA, one row per (cell, env)
    excluded: pl.DataFrame  # EXCLUDED_SCHEMA
    provenance: pl.DataFrame  # one row per log found
    warnings: tuple[str, ...]


def logged_value(config_json: str, name: str) -> Any:
    """A dotted field of a logged configuration, at its default where the log leaves it out
    (fields are logged only away from some defaults)."""
    from explorer.config import RunConfig

    node: Any = RunConfig.from_dict(json.loads(config_json))
    for part in name.split("."):
        node = getattr(node, part)
    return node


def setting_mismatch(config_json: str | None, cell: Cell) -> str | None:
    """Why a run's logged configuration is not the cell's, or None."""
    if config_json is None:
        return None  # an unreadable log: select_runs gives its reason
    try:
        for name, want in cell.expected.items():
            got = logged_value(config_json, name)
            if got != want:
                return f"logged {name} = {got!r}, the cell {cell.name} is {want!r}"
    except (InputError, AttributeError, ValueError) as exc:
        return f"logged configuration unreadable ({exc})"
    return None


def _logs_under(folder: Path) -> list[Path]:
    try:
        return find_logs(folder) if folder.is_dir() else []
    except InputError:
        return []


def _times_rows(cell: str, row: dict[str, Any], stop: float | None) -> list[dict[str, Any]]:
    total = float(row["exploration_time_s"])
    t95 = row["time_to_95_s"]
    reached95 = t95 is not None and not math.isnan(t95)
    finished = row["status"] == "finished"
    if cell == STOP:
        finished = stop is not None
        total = stop if stop is not None else total
        reached95 = reached95 and t95 <= total
    base = {k: row[k] for k in ("env", "method", "seed", "log")} | {"cell": cell}
    return [
        base | {"criterion": "exploration_time_s", "t_s": total, "finished": finished,
                "at_end": not finished},
        base | {"criterion": "time_to_95_s", "t_s": t95 if reached95 else total,
                "finished": finished, "at_end": not reached95},
    ]  # fmt: skip


def load_study(
    root: Path,
    *,
    envs: Sequence[str] = ENVS,
    cells: Sequence[Cell] = CELLS,
    cache_dir: Path | None = None,
    progress: bool = False,
    on_warning: Callable[[str], None] = warn,
) -> Study:
    """Every cell's counted runs under ``root`` (module docstring). InputError when ``root``
    is not a folder or no cell folder holds a log."""
    if not root.is_dir():
        raise InputError(f"no study folder {root}")
    cache = check_cache_dir(cache_dir if cache_dir is not None else default_cache_dir())
    logs = {c.name: _logs_under(root / c.name) for c in cells if not c.derived}
    if not any(logs.values()):
        folders = ", ".join(c.name for c in cells if not c.derived)
        raise InputError(
            f"no logs under {root}/{{{folders}}}; run docs/results/why/run_why.sh first"
        )
    all_runs = load_runs(
        [p for ps in logs.values() for p in ps],
        cache_dir=cache,
        progress=progress,
        on_warning=on_warning,
    )
    cell_of = {str(p): name for name, ps in logs.items() for p in ps}
    all_runs = all_runs.with_columns(
        pl.col("log").replace_strict(cell_of, default=None).alias("cell")
    )
    warnings: list[str] = []
    counted_parts: list[pl.DataFrame] = []
    excluded: list[dict[str, Any]] = []
    availability: list[dict[str, Any]] = []
    provenance: list[dict[str, Any]] = []
    stops: dict[str, float | None] = {}
    for cell in cells:
        if cell.derived:
            continue
        folder = root / cell.name
        rows = all_runs.filter(pl.col("cell") == cell.name)
        if rows.is_empty():
            why = f"no folder {folder}" if not folder.is_dir() else f"{folder} holds no logs"
            availability += [_not_run(cell.name, e, why) for e in envs]
            continue
        keep: list[dict[str, Any]] = []
        for r in rows.iter_rows(named=True):
            reason = _left_out(r, cell, envs)
            if reason is None:
                keep.append(r)
            else:
                excluded.append(_excluded(cell.name, r, reason))
        kept = pl.DataFrame(keep, schema=rows.schema)
        try:
            selection = select_runs(kept)
        except InputError as exc:
            why = f"not analysed: {exc}"
            warnings.append(f"{cell.name}: {why}")
            availability += [_not_run(cell.name, e, why) for e in envs]
            continue
        warnings += [f"{cell.name}: {w}" for w in selection.warnings]
        for r in selection.excluded.iter_rows(named=True):
            excluded.append(_excluded(cell.name, r, r["reason"]))
        counted = selection.counted
        counted_parts.append(counted)
        for env in envs:
            sub = counted.filter(pl.col("env") == env)
            if sub.is_empty():
                n_left = sum(1 for r in excluded if r["cell"] == cell.name and r["env"] == env)
                why = (
                    f"no counted run ({n_left} left out, see the excluded runs)"
                    if n_left
                    else f"no logs of {env} under {folder}"
                )
                availability.append(_not_run(cell.name, env, why))
                continue
            availability.append(
                {
                    "cell": cell.name,
                    "env": env,
                    "status": "run",
                    "runs": sub.height,
                    "detail": _method_counts(sub, cell.methods),
                }
            )
    counted_all = pl.concat(counted_parts) if counted_parts else all_runs.clear()
    used = set(counted_all["log"])
    wanted_stop = any(c.name == STOP for c in cells)
    for r in all_runs.iter_rows(named=True):
        stop = wanted_stop and r["cell"] == BASELINE and r["log"] in used
        try:
            facts = log_facts(Path(r["log"]), r["log_sha256"], stop=stop, cache_dir=cache)
        except (InputError, OSError) as exc:
            facts = {"problem": str(exc)}
        if stop:
            stops[r["log"]] = facts.get("stop_time_s")
        provenance.append(
            {
                "cell": r["cell"],
                "env": r["env"],
                "method": r["method"],
                "seed": r["seed"],
                "status": r["status"],
                "used": r["log"] in used,
                "log": r["log"],
                "log_sha256": r["log_sha256"],
                "git_commit": facts.get("git_commit", ""),
                "source_sha256": facts.get("source_sha256", ""),
                "weights_sha256": facts.get("weights_sha256", ""),
                "wall_time_s": r["wall_time_s"],
            }
        )
    times = []
    for r in counted_all.iter_rows(named=True):
        times += _times_rows(r["cell"], r, None)
        if wanted_stop and r["cell"] == BASELINE:
            times += _times_rows(STOP, r, stops.get(r["log"]))
    if wanted_stop:
        for env in envs:
            base = next(a for a in availability if a["cell"] == BASELINE and a["env"] == env)
            availability.append(
                {**base, "cell": STOP}
                if base["status"] == "run"
                else _not_run(STOP, env, f"the baseline is not run there ({base['detail']})")
            )
    order = {c.name: i for i, c in enumerate(cells)}
    return Study(
        root=root,
        cells=tuple(cells),
        envs=tuple(envs),
        times=pl.DataFrame(times, schema=TIMES_SCHEMA),
        runs=counted_all,
        availability=pl.DataFrame(availability, schema=AVAILABILITY_SCHEMA).sort(
            pl.col("cell").replace_strict(order, default=len(order)), "env"
        ),
        excluded=pl.DataFrame(excluded, schema=EXCLUDED_SCHEMA),
        provenance=pl.DataFrame(provenance, schema=PROVENANCE_SCHEMA),
        warnings=tuple(warnings),
    )


def _left_out(r: dict[str, Any], cell: Cell, envs: Sequence[str]) -> str | None:
    """Why a run under a cell's folder is not one of the cell's runs (None: it is)."""
    if r["env"] is not None and r["env"] not in envs:
        return f"environment {r['env']} is not one of the plan's ({', '.join(envs)})"
    if r["method"] is not None and r["method"] not in cell.methods:
        return f"method {r['method']} is not one of the cell's ({', '.join(cell.methods)})"
    return setting_mismatch(r["config_json"], cell)


def _not_run(cell: str, env: str, why: str) -> dict[str, Any]:
    return {"cell": cell, "env": env, "status": "not run", "runs": 0, "detail": why}


def _excluded(cell: str, r: dict[str, Any], why: str) -> dict[str, Any]:
    return {"cell": cell, "log": r["log"], "env": r["env"], "method": r["method"],
            "seed": r["seed"], "reason": why}  # fmt: skip


def _method_counts(sub: pl.DataFrame, methods: Sequence[str]) -> str:
    counts = dict(sub.group_by("method").len().iter_rows())
    parts = [f"{m} {counts.get(m, 0)}" + (" (not run)" if not counts.get(m) else "")
             for m in methods]  # fmt: skip
    return ", ".join(parts)
