"""One row per run, read from its MCAP log: the facts every table and figure starts from."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import polars as pl

from recorder import LogData, read_log

RUN_COLUMNS = {
    "env": pl.String,
    "method": pl.String,
    "seed": pl.Int64,
    "status": pl.String,
    "exploration_time_s": pl.Float64,
    "coverage": pl.Float64,
    "time_to_90_s": pl.Float64,
    "time_to_95_s": pl.Float64,
    "decision_steps": pl.Int64,
    "path_length_m": pl.Float64,
    "wall_time_s": pl.Float64,
    "log": pl.String,
}


def time_to_coverage(times_s: np.ndarray, coverage: np.ndarray, level: float) -> float:
    """First simulated time at which coverage reaches ``level`` (NaN if never)."""
    hit = np.flatnonzero(coverage >= level)
    return float(times_s[hit[0]]) if len(hit) else float("nan")


def run_row(log: LogData) -> dict[str, object]:
    """The summary facts of one run; coverage times come from the 10 Hz scan records."""
    config = log.start.config
    times = np.array([s.sim_time_s for s in log.scans], np.float64)
    cover = np.array([s.coverage for s in log.scans], np.float64)
    summary = log.summary
    return {
        "env": Path(str(config["env_path"])).stem,
        "method": str(config["method"]),
        "seed": int(config["seed"]),
        "status": log.status,
        "exploration_time_s": summary.exploration_time_s if summary else float(times[-1]),
        "coverage": summary.coverage if summary else float(cover[-1]),
        "time_to_90_s": time_to_coverage(times, cover, 0.90),
        "time_to_95_s": time_to_coverage(times, cover, 0.95),
        "decision_steps": summary.decision_steps if summary else len(log.steps),
        "path_length_m": summary.path_length_m if summary else float("nan"),
        "wall_time_s": summary.wall_time_s if summary else float("nan"),
        "log": str(log.path),
    }


def load_runs(paths: Iterable[Path]) -> pl.DataFrame:
    """A DataFrame with one row per log (columns: RUN_COLUMNS)."""
    rows = [run_row(read_log(p)) for p in sorted(paths)]
    return pl.DataFrame(rows, schema=RUN_COLUMNS)


def coverage_curves(paths: Iterable[Path]) -> pl.DataFrame:
    """Long table (env, method, seed, sim_time_s, coverage) of every scan of every run."""
    frames = []
    for p in sorted(paths):
        log = read_log(p)
        row = run_row(log)
        frames.append(
            pl.DataFrame(
                {
                    "sim_time_s": [s.sim_time_s for s in log.scans],
                    "coverage": [s.coverage for s in log.scans],
                }
            ).with_columns(
                pl.lit(row["env"]).alias("env"),
                pl.lit(row["method"]).alias("method"),
                pl.lit(row["seed"]).alias("seed"),
            )
        )
    return pl.concat(frames) if frames else pl.DataFrame()
