"""Where a sweep's runs execute: in this process, a local process pool, or a Ray cluster.

An executor takes jobs and a ``run(job) -> dict`` function and yields ``(job, result)`` as
runs end, in completion order. ``run`` never raises for a failed run (it returns
``{"error": line}``), so one bad run does not stop the others. A worker process that dies
(killed, out of memory) is replaced: the local pool is rebuilt and the runs that had not
ended are submitted again; Ray retries the task on another worker.

- ``inline``: one run after the other in this process (debugging, tests).
- ``local``: a forkserver process pool, one process per run at a time (the default).
- ``ray``: one Ray task per run (``ray`` is an optional extra, imported only here). With an
  ``address`` it joins a running cluster: ``HOST:PORT`` of its head (what ``ray start --head
  --port PORT`` listens on; ``tests/test_ray_cluster.py``), or ``auto`` (the cluster started
  on this machine); else it starts a local Ray instance with ``workers`` CPUs. Every node
  must see the output folder at the same path (a shared file system) and have the same
  explog sources installed; a worker whose sources differ refuses the run.

The local Ray instance listens on loopback only, and with Ray's token authentication: its
node address is 127.0.0.1 (Ray's local-only mode, ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``,
so that ``ray.init`` does not swap 127.0.0.1 for the machine's address; the GCS, raylet,
workers and runtime-env agent then bind 127.0.0.1), no dashboard, and ``RAY_AUTH_MODE=token``
with a fresh token in a 0600 file of a 0700 temporary folder (``RAY_AUTH_TOKEN_PATH``; not
``~/.ray/auth_token``), removed when the sweep ends. The sweep's first line names the token
file and every listening socket of the instance that is not on loopback (none, with Ray
2.61), so that whatever Ray opens beyond loopback is named and token-protected.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import secrets
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, TypeVar

from explorer.errors import InputError

J = TypeVar("J")
Result = dict[str, Any]

EXECUTORS = ("local", "ray", "inline")

STOP_GRACE_S = 60.0
"""After SIGINT/SIGTERM, how long the driver waits for running runs to close their logs."""
_driver_gone = threading.Event()
_in_run = threading.Event()


def _watch_driver(driver_pid: int, period_s: float = 0.5) -> None:
    """Worker thread: once the driver is gone (even SIGKILLed), stop the run in progress as
    a signal would (it closes its log as interrupted) and exit; an idle worker exits at once.

    A watch of the driver's pid rather than a parent-death signal: the pool's parent is
    multiprocessing's forkserver, which a signal to the process group also ends, and a
    second signal on top of the driver's own would cut the run's close short."""
    while True:
        time.sleep(period_s)
        try:
            os.kill(driver_pid, 0)
            continue
        except PermissionError:
            continue
        except ProcessLookupError:
            pass
        _driver_gone.set()
        if not _in_run.is_set():
            os._exit(1)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(STOP_GRACE_S)
        os._exit(1)


def worker_init(driver_pid: int) -> None:
    """Pool worker start-up: its own session (a signal to the sweep's process group reaches
    the driver, which stops each run once, not every worker twice) and a thread that ends
    it when the driver is gone."""
    from explog import signals

    with contextlib.suppress(OSError):
        os.setsid()
    for signum in signals.SIGNALS:  # idle: remember it (a run in progress stops on its own)
        signal.signal(signum, lambda s, _frame: signals.received.append(s))
    threading.Thread(target=_watch_driver, args=(driver_pid,), daemon=True).start()


def in_worker_run(run: Callable[[J], Result], job: J) -> Result:
    """``run(job)`` in a pool worker, marked as in progress for the driver watcher; once the
    worker was signalled, the jobs already queued to it are not started."""
    from explog import signals

    if _driver_gone.is_set():
        os._exit(1)
    if signals.received:
        return {"error": "not started: the sweep was interrupted", "interrupted": True}
    _in_run.set()
    try:
        return run(job)
    finally:
        _in_run.clear()
        if _driver_gone.is_set():
            os._exit(1)


def _stop_pool(pool: ProcessPoolExecutor, pending: dict[Future[Result], Any], signum: int) -> None:
    """Cancel the queue, stop each running run once with ``signum`` (it closes its log as
    interrupted) and wait for the workers, at most :data:`STOP_GRACE_S`, then kill them."""
    ignored = {}
    if threading.current_thread() is threading.main_thread():  # a further signal waits
        ignored = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for fut in pending:
            fut.cancel()
        processes = list((getattr(pool, "_processes", None) or {}).values())
        for proc in processes:
            with contextlib.suppress(OSError, ValueError, AttributeError, TypeError):
                os.kill(proc.pid, signum)
        pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in processes:
            proc.join(max(0.0, deadline - time.monotonic()))
        for proc in processes:
            if proc.is_alive():
                proc.kill()
                proc.join(5)
    finally:
        for s, old in ignored.items():
            signal.signal(s, old)


def _signum(exc: BaseException) -> int:
    from explog import signals

    found = getattr(exc, "signum", None)
    if isinstance(found, int):
        return found
    return signals.received[-1] if signals.received else int(signal.SIGTERM)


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
            pool = ProcessPoolExecutor(
                max_workers=workers,
                mp_context=context,
                initializer=worker_init,
                initargs=(os.getpid(),),
            )
            pending: dict[Future[Result], J] = {}
            try:
                pending = {pool.submit(in_worker_run, run, j): j for j in todo}
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        job = pending.pop(fut)
                        result = fut.result()  # BrokenProcessPool if a worker died
                        todo.remove(job)
                        yield job, result
            except (KeyboardInterrupt, GeneratorExit) as exc:  # SIGINT/SIGTERM in the driver
                # (GeneratorExit: the signal landed in the caller's loop, which closes us)
                _stop_pool(pool, pending, _signum(exc))
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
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
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    started_here = not ray.is_initialized()
    with contextlib.ExitStack() as stack:
        where = ""
        if started_here and address:
            try:
                ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                line = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                raise InputError(f"cannot join the Ray cluster at {address}: {line}") from None
        elif started_here:
            token = stack.enter_context(local_ray_security())
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                _node_ip_address=LOOPBACK,
            )
            stack.callback(ray.shutdown)  # before the token goes (the stack unwinds in order)
            exposed = ", ".join(f"{name} {addr}" for name, addr in listening_beyond_loopback())
            where = (
                f"; a local instance on {LOOPBACK}"
                + (f", also listening on {exposed}" if exposed else " only")
                + f", token authentication (token in {token}, mode 0600, removed at the end)"
            )
        if on_start is not None:
            on_start(f"ray: {ray.cluster_resources().get('CPU', 0):.0f} CPUs{where}")
        _restore_signal_handlers(handlers)
        yield from _ray_tasks(ray, jobs, run, max_retries, started_here and bool(address))


def _ray_tasks(
    ray: Any, jobs: Sequence[J], run: Callable[[J], Result], max_retries: int, shut_down: bool
) -> Iterator[tuple[J, Result]]:
    """Submit the tasks and yield results as they end; ``shut_down``: ray.shutdown() after."""
    refs: dict[Any, J] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=max_retries)(run)
        refs = {task.remote(job): job for job in jobs}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
            for ref in done:
                job = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # retries used up: report and go on
                    result = {"error": f"ray task failed: {type(exc).__name__}: {exc}"}
                yield job, result
    except KeyboardInterrupt:  # SIGINT/SIGTERM in the driver: stop every task, then go
        for ref in refs:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=False)
        with contextlib.suppress(Exception):
            ray.wait(list(refs), num_returns=len(refs), timeout=STOP_GRACE_S)
        raise
    finally:
        if shut_down:
            ray.shutdown()


LOOPBACK = "127.0.0.1"
_RAY_ENV = (
    "RAY_AUTH_MODE",
    "RAY_AUTH_TOKEN",
    "RAY_AUTH_TOKEN_PATH",
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER",
)


@contextlib.contextmanager
def local_ray_security() -> Iterator[Path]:
    """While a local Ray instance starts and runs: loopback-only mode and token
    authentication with a fresh token file (module docstring); yields the token's path. The
    environment, Ray's cached token and the constant are put back, and the folder removed."""
    import ray._private.ray_constants as ray_constants

    folder = Path(tempfile.mkdtemp(prefix="explog-ray-"))  # 0700
    token = folder / "auth_token"
    fd = os.open(token, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32))
    saved = {k: os.environ.get(k) for k in _RAY_ENV}
    saved_cluster = ray_constants.ENABLE_RAY_CLUSTER
    os.environ.pop("RAY_AUTH_TOKEN", None)  # a token in the environment would win over ours
    os.environ.update(
        RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token), RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0"
    )
    ray_constants.ENABLE_RAY_CLUSTER = False  # read by ray.init: the node address stays loopback
    _reset_ray_token_cache()
    try:
        yield token
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved_cluster
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        _reset_ray_token_cache()
        shutil.rmtree(folder, ignore_errors=True)


def _reset_ray_token_cache() -> None:
    """Ray's C++ token loader caches the first token it read: a second sweep in this process
    brings a new one."""
    with contextlib.suppress(Exception):
        from ray._raylet import AuthenticationTokenLoader  # type: ignore[attr-defined]

        AuthenticationTokenLoader.instance().reset_cache()


def listening_beyond_loopback() -> list[tuple[str, str]]:
    """(process name, address:port) of every listening TCP socket of this process and its
    children (the local Ray instance) that is not on loopback; [] when psutil is missing."""
    try:
        import psutil
    except ImportError:
        return []
    me = psutil.Process()
    out = []
    for proc in [me, *me.children(recursive=True)]:
        with contextlib.suppress(psutil.Error):
            for conn in proc.net_connections(kind="inet"):
                if conn.status == psutil.CONN_LISTEN and not is_loopback(conn.laddr.ip):
                    out.append((proc.name(), f"{conn.laddr.ip}:{conn.laddr.port}"))
    return out


def is_loopback(ip: str) -> bool:
    """127.0.0.0/8, ::1 and the IPv4-mapped ::ffff:127.x (a dual-stack socket on loopback)."""
    import ipaddress

    address = ipaddress.ip_address(ip.split("%")[0])
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        address = address.ipv4_mapped
    return address.is_loopback


def _restore_signal_handlers(handlers: dict[Any, Any]) -> None:
    """``ray.init`` replaces the driver's SIGTERM handler (it would exit 15 with a dump):
    put explog's back, so a signal ends the sweep like the other executors."""
    if threading.current_thread() is not threading.main_thread():
        return
    for signum, handler in handlers.items():
        if handler is not None:
            with contextlib.suppress(ValueError, TypeError):
                signal.signal(signum, handler)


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
    from explorer.validation import check_count

    check_count("--workers", workers, low=1)
    if address and executor != "ray":
        raise InputError("--address names a Ray cluster; use it with --executor ray")
    if executor == "inline":
        return run_inline(jobs, run)
    if executor == "local":
        return run_local(jobs, run, workers=workers, on_restart=on_note)
    return run_ray(jobs, run, workers=workers, address=address, on_start=on_note)
