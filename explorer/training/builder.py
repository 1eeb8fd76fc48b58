"""``explog dataset build``: explore plans in parallel processes, resumably, with progress.

A plan whose file already exists is not explored again (its manifest row is recomputed from
the file); the manifest is rewritten after every finished plan, so an interrupted build loses
at most the plans in flight. A plan that raises is reported on stderr and left for a rerun.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from explorer.training.dataset import (
    DatasetConfig,
    build_plan_samples,
    plan_file,
    plan_row,
    write_manifest,
)

PlanFn = Callable[[int, str, DatasetConfig], dict[str, Any]]


def _init_worker() -> None:
    # One compute thread per process: the parallelism comes from processes.
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def build_dataset(
    config: DatasetConfig,
    *,
    workers: int = 2,
    progress: bool = True,
    plan_fn: PlanFn = build_plan_samples,
) -> Path:
    """Build (or finish building) the dataset; returns the manifest path."""
    from explorer.progress import progress_bar

    Path(config.out_dir).mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    todo: list[tuple[int, str]] = []
    for seed, split in config.plans():
        path = plan_file(config, seed, split)
        if path.is_file():
            rows.append(plan_row(path, seed, split))
        else:
            todo.append((seed, split))
    write_manifest(config, rows)
    failed: list[str] = []
    bar = progress_bar(len(todo), desc="plans", unit="plan", enabled=progress)
    bar.set_postfix(samples=sum(r["samples"] for r in rows))
    try:
        if workers <= 1:
            for seed, split in todo:
                try:
                    rows.append(plan_fn(seed, split, config))
                except Exception as exc:  # one bad plan must not stop the build
                    failed.append(f"{seed}: {type(exc).__name__}: {exc}")
                write_manifest(config, rows)
                bar.update(1)
                bar.set_postfix(samples=sum(r["samples"] for r in rows))
        else:
            ctx = multiprocessing.get_context("forkserver")
            with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker) as pool:
                pending: set[Future[dict[str, Any]]] = set()
                futures: dict[Future[dict[str, Any]], int] = {}
                queue = list(todo)
                while queue or pending:
                    while queue and len(pending) < 2 * workers:
                        seed, split = queue.pop(0)
                        fut = pool.submit(plan_fn, seed, split, config)
                        futures[fut] = seed
                        pending.add(fut)
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        try:
                            rows.append(fut.result())
                        except Exception as exc:  # one bad plan must not stop the build
                            failed.append(f"{futures[fut]}: {type(exc).__name__}: {exc}")
                        bar.update(1)
                    write_manifest(config, rows)
                    bar.set_postfix(samples=sum(r["samples"] for r in rows))
    finally:
        bar.close()
    for line in failed:
        print(f"plan {line} (not written; a rerun retries it)", file=sys.stderr)
    return write_manifest(config, rows)
