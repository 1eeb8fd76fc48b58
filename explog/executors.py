"""Where a sweep's runs execute: in this process, a local process pool, or a Ray cluster.

An executor takes jobs and a ``run(job) -> dict`` function and yields ``(job, result)`` as
runs end, in completion order. ``run`` never raises for a failed run (it returns
``{"error": line}``), so one bad run does not stop the others. A worker process that dies
(killed, out of memory) is replaced: the local pool is rebuilt and the runs that had not
ended are submitted again; Ray retries the task on another worker.

- ``inline``: one run after the other in this process (debugging, tests).
- ``local``: a forkserver process pool, one process per run at a time (the default).
- ``ray``: one Ray task per run (``ray`` is an optional extra, imported only here). With an
  ``address`` it joins a running cluster; else it starts a local Ray instance with ``workers``
  CPUs. Every node must see the output folder at the same path (a shared file system) and have
  the same explog sources installed; a worker whose sources differ refuses the run.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from explorer.errors import InputError

J = TypeVar("J")
Result = dict[str, Any]

EXECUTORS = ("local", "ray", "inline")


def run_inline(jobs: Sequence[J], run: Callable[[J], Result]) -> Iterator[tuple[J, Result]]:
    for job in jobs:
        yield job, run(job)


def run_local(
    jobs: Sequence[J],
    run: Callable[[J], Result],
    *,
    workers: int,
    max_pool_restarts: int = 3,
    on_restart: Callable[[str], None] | None = None,
) -> Iterator[tuple[J, Result]]:
    """A forkserver pool; a dead worker breaks the pool, which is rebuilt (at most
    ``max_pool_restarts`` times; then the runs left are reported failed)."""
    todo = list(jobs)
    restarts = 0
    context = multiprocessing.get_context("forkserver")
    while todo:
        try:
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                pending: dict[Future[Result], J] = {pool.submit(run, j): j for j in todo}
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        job = pending.pop(fut)
                        result = fut.result()  # BrokenProcessPool if a worker died
                        todo.remove(job)
                        yield job, result
        except BrokenProcessPool:
            restarts += 1
            if restarts > max_pool_restarts:
                for job in todo:
                    yield job, {"error": "its worker process died repeatedly"}
                return
            if on_restart is not None:
                on_restart(
                    f"a worker process died; pool restarted ({restarts}/{max_pool_restarts}), "
                    f"{len(todo)} runs submitted again"
                )


def run_ray(
    jobs: Sequence[J],
    run: Callable[[J], Result],
    *,
    workers: int,
    address: str | None = None,
    max_retries: int = 3,
    on_start: Callable[[str], None] | None = None,
) -> Iterator[tuple[J, Result]]:
    """One Ray task per job; a task whose worker dies is retried up to ``max_retries`` times."""
    try:
        import ray
    except ImportError:
        raise InputError(
            "--executor ray needs Ray: pip install 'explog[ray]' (or pip install ray)"
        ) from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    if on_start is not None:
        on_start(f"ray: {ray.cluster_resources().get('CPU', 0):.0f} CPUs")
    try:
        task = ray.remote(num_cpus=1, max_retries=max_retries)(run)
        refs = {task.remote(job): job for job in jobs}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                job = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # retries used up: report and go on
                    result = {"error": f"ray task failed: {type(exc).__name__}: {exc}"}
                yield job, result
    finally:
        if started_here:
            ray.shutdown()


def execute(
    jobs: Sequence[J],
    run: Callable[[J], Result],
    *,
    executor: str = "local",
    workers: int = 2,
    address: str | None = None,
    on_note: Callable[[str], None] | None = None,
) -> Iterator[tuple[J, Result]]:
    """Dispatch to the named executor (see the module docstring)."""
    if executor not in EXECUTORS:
        raise InputError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    if address and executor != "ray":
        raise InputError("--address names a Ray cluster; use it with --executor ray")
    if executor == "inline":
        return run_inline(jobs, run)
    if executor == "local":
        return run_local(jobs, run, workers=workers, on_restart=on_note)
    return run_ray(jobs, run, workers=workers, address=address, on_start=on_note)
