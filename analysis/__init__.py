"""analysis: explog logs into polars frames, tables, statistics, figures and a report.

Reads MCAP logs through :func:`recorder.read_log`; never simulates. The only package that
uses polars.

Loading (the public API; each takes a log, a folder searched recursively for ``*.mcap``, or a
list of both, and returns one polars DataFrame with a fixed schema):

- :func:`load_runs` -- one row per log: env, method, seed, status (finished, capped, stalled,
  interrupted, truncated, or corrupt for a log that could not be read), configuration hash,
  code version, weights, exploration time, coverage, times to 90/95% coverage, path length.
  Schema :data:`RUN_SCHEMA`.
- :func:`load_steps` -- one row per decision: pose, goal frontier and viewpoint, information,
  utility, logged path cost, why the previous goal ended, wall-clock timings.
  Schema :data:`STEP_SCHEMA`.
- :func:`load_viewpoints` -- one row per viewpoint x scoring metric: position, best yaw,
  value, path cost (recomputed from the logged map), utility, whether the run chose it and
  whether that metric would have. Schema :data:`VIEWPOINT_SCHEMA`.
- :func:`load_coverage` -- one row per scan (10 Hz): simulated time, pose, coverage.
  Schema :data:`COVERAGE_SCHEMA`.
- :func:`load_frames` -- several of these at once, reading each log once.

Every frame has a ``log`` column (the path as found) to join on. Keyword options shared by
all loaders: ``cache_dir`` (default ``$EXPLOG_CACHE_DIR`` or the user's cache directory,
never under ``datasets/``), ``use_cache``, ``progress`` (a progress bar on stderr) and
``on_warning`` (called with one line per unreadable log; default: print it on stderr).
Frames are cached as Parquet keyed by each log's sha256, so a second load reads no MCAP.

Example::

    import analysis
    runs = analysis.load_runs("runs/sweep")
    steps = analysis.load_steps("runs/sweep").join(runs.select("log", "method"), on="log")
"""

from analysis.frames import COVERAGE_SCHEMA, RUN_SCHEMA, STEP_SCHEMA, VIEWPOINT_SCHEMA
from analysis.loading import (
    Frames,
    find_logs,
    load_coverage,
    load_frames,
    load_runs,
    load_steps,
    load_viewpoints,
)

__all__ = [
    "COVERAGE_SCHEMA",
    "RUN_SCHEMA",
    "STEP_SCHEMA",
    "VIEWPOINT_SCHEMA",
    "Frames",
    "find_logs",
    "load_coverage",
    "load_frames",
    "load_runs",
    "load_steps",
    "load_viewpoints",
]
