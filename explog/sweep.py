"""Sweeps: many runs over (env, method, seed) in a process pool, resumable.

Each run's directory holds its log and, once it finished writing, a ``DONE.json`` marker with
the configuration hash and the sha256 of the log. A rerun skips runs whose marker matches
their configuration, so an interrupted sweep resumes where it stopped. Workers are
forkserver processes; if one dies (out of memory, killed), the pool is rebuilt and the runs
that had not finished are submitted again.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from explorer.config import RunConfig

DONE = "DONE.json"


@dataclass(frozen=True)
class SweepJob:
    """One run of a sweep."""

    config: RunConfig
    out_dir: Path
    rrd: bool = False

    @property
    def key(self) -> str:
        return config_hash(self.config)


def config_hash(config: RunConfig) -> str:
    """sha256 over the canonical JSON of the resolved configuration (16 hex digits)."""
    text = json.dumps(config.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def is_done(job: SweepJob) -> bool:
    """True if the job's marker names its configuration and the log still matches it."""
    marker = job.out_dir / DONE
    if not marker.is_file():
        return False
    try:
        done = json.loads(marker.read_text())
        log = job.out_dir / "run.mcap"
        return bool(done["config_hash"] == job.key and file_sha256(log) == done["mcap_sha256"])
    except (OSError, ValueError, KeyError):
        return False


def _run_job(job: SweepJob) -> dict[str, Any]:
    """Worker: one run, then its done marker (written atomically)."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    from explog.commands.run import run_experiment

    result = run_experiment(job.config, job.out_dir, rrd=job.rrd, overwrite=True, background=False)
    marker = {
        "config_hash": job.key,
        "mcap_sha256": file_sha256(result.mcap_path),
        "status": result.summary.status,
        "exploration_time_s": result.summary.exploration_time_s,
        "coverage": result.summary.coverage,
    }
    tmp = job.out_dir / (DONE + ".partial")
    tmp.write_text(json.dumps(marker, indent=1))
    os.replace(tmp, job.out_dir / DONE)
    return marker


def run_sweep(
    jobs: Sequence[SweepJob],
    *,
    workers: int = 2,
    on_done: Callable[[SweepJob, dict[str, Any]], None] | None = None,
    max_pool_restarts: int = 3,
) -> list[SweepJob]:
    """Run every job not already done; returns the jobs that were run now."""
    todo = [j for j in jobs if not is_done(j)]
    ran: list[SweepJob] = []
    restarts = 0
    context = multiprocessing.get_context("forkserver")
    while todo:
        pending: dict[Future[dict[str, Any]], SweepJob] = {}
        try:
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                pending = {pool.submit(_run_job, j): j for j in todo}
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        job = pending.pop(fut)
                        marker = fut.result()
                        todo.remove(job)
                        ran.append(job)
                        if on_done is not None:
                            on_done(job, marker)
        except BrokenProcessPool:
            restarts += 1
            if restarts > max_pool_restarts:
                raise
    return ran
