"""One way to fan work out: serially, over a local process pool, or over Ray tasks.

Every fan-out of semtrack (``eval single`` per home, ``eval track`` per walk, ``dataset make``
per home, a batch ``replay`` per recording) goes through ``map_tasks``::

    results = map_tasks(evaluate_walk, tasks, workers=2)            # local process pool
    results = map_tasks(evaluate_walk, tasks, ray=True)             # a local Ray cluster
    results = map_tasks(evaluate_walk, tasks, ray="10.0.0.5:6379")  # an existing one
    for r in results:
        r.value if r.ok else r.error

* ``fn`` is a module-level function (it is pickled by reference) and each task a pure function
  of its input: every random draw is seeded by the input, so a task gives the same value
  wherever it runs, and the results (in input order) are identical to the serial run's.
* A task that raises does not stop the others: its ``TaskResult`` carries the error (type and
  message) and ``describe(input)``; ``failures`` formats them for the user.
* Progress is one tqdm bar over tasks (to stderr), whichever executor runs them.
* Without ``workers`` or ``ray`` the tasks run serially in this process (the default).

Ray is an optional extra (``pip install 'semtrack[ray]'``); asking for it without it, or for an
address no cluster answers at, is one ``SemtrackError`` line naming it. A cluster of other
machines needs semtrack installed on each of them (the tasks import it).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Generic, TypeVar

from .errors import SemtrackError

logger = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

#: What ``--ray`` takes: False/None (no Ray), True or ``"local"`` (start a local cluster), or an
#: address of a running cluster (``"auto"``, ``"HOST:PORT"``, ``"ray://HOST:10001"``).
RayTarget = bool | str | None


class ParallelError(SemtrackError):
    """The executor could not be set up (a missing extra, an unreachable cluster, bad workers)."""


@dataclass(frozen=True)
class TaskResult(Generic[R]):
    """One task's outcome, in input order: its ``value``, or the ``error`` it raised (``"Type:
    message"``, with the worker's ``traceback``) and what it was run on (``input``)."""

    index: int
    input: str
    value: R | None = None
    error: str | None = None
    traceback: str | None = None
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class _Outcome(Generic[R]):
    value: R | None
    error: str | None
    traceback: str | None
    seconds: float


def _call(fn: Callable[[T], R], task: T) -> _Outcome[R]:
    """Run one task, capturing any exception (so that a worker never dies of one)."""
    t0 = time.perf_counter()
    try:
        value = fn(task)
    except Exception as exc:  # reported with the task's input; the other tasks go on
        return _Outcome(None, f"{type(exc).__name__}: {exc}", traceback.format_exc(), time.perf_counter() - t0)
    return _Outcome(value, None, None, time.perf_counter() - t0)


def _worker_terminated(signum: int, frame: object) -> None:
    """SIGTERM in a pool worker (the parent ending the pool, or a signal to the whole group):
    remove this worker's temporary files and end at once, quietly (no traceback)."""
    from .atomic import remove_temporaries

    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one while this runs changes nothing
    remove_temporaries()
    os._exit(128 + signal.SIGTERM)


def _init_worker() -> None:
    """A pool worker: one compute thread (the pool is the parallelism). Ctrl-C reaches the
    whole process group: a worker ignores SIGINT and leaves the decision to the parent, which
    ends the pool with SIGTERM (``_worker_terminated``); the temporary files a forked worker
    inherited belong to the parent, not to it."""
    from . import atomic

    atomic.forget_temporaries()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_terminated)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    torch = sys.modules.get("torch")  # only when already imported: importing it costs seconds
    if torch is not None:
        torch.set_num_threads(1)


# --------------------------------------------------------------------------- Ray


def ray_available() -> bool:
    """Whether the Ray extra is installed."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def ray_init(target: RayTarget = True, num_cpus: int | None = None) -> float:
    """Connect to (or start) Ray unless it already runs in this process; returns the seconds
    it took (0 when already connected).

    :param target: True or ``"local"``: start a local cluster (``num_cpus`` CPUs, default all);
        an address string: connect to that cluster.
    :raises ParallelError: Ray is not installed, or no cluster answers at the address.
    """
    if not ray_available():
        raise ParallelError("--ray needs Ray, which is not installed: pip install 'semtrack[ray]'")
    import ray

    if ray.is_initialized():
        return 0.0
    t0 = time.perf_counter()
    address = None if target in (True, "local", "", None) else str(target)
    os.environ.setdefault("RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO", "0")
    if address is not None and address != "auto":
        _check_reachable(address)
    kwargs: dict[str, object] = {"include_dashboard": False, "log_to_driver": True, "configure_logging": False}
    try:
        if address is None:
            ray.init(num_cpus=num_cpus, **kwargs)  # type: ignore[arg-type]
        else:
            ray.init(address=address, **kwargs)  # type: ignore[arg-type]
    except (ConnectionError, RuntimeError, ValueError, TimeoutError, ImportError) as exc:
        where = f"at {address}" if address else "locally"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ParallelError(f"cannot start or reach a Ray cluster {where}: {first}") from None
    seconds = time.perf_counter() - t0
    logger.info(
        "Ray %s in %.1f s (%s CPUs)",
        "started" if address is None else f"connected to {address}",
        seconds,
        ray.cluster_resources().get("CPU"),
    )
    return seconds


def _check_reachable(address: str) -> None:
    """Fail fast (Ray itself retries a dead address for minutes): a TCP connection to HOST:PORT."""
    import socket

    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ParallelError(f"--ray {address}: expected auto, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=3.0):
            pass
    except OSError as exc:
        raise ParallelError(f"cannot reach a Ray cluster at {address}: {exc.strerror or exc}") from None


def ray_shutdown() -> None:
    """Stop this process's Ray connection (and the local cluster it started), if any."""
    if ray_available():
        import ray

        if ray.is_initialized():
            ray.shutdown()


def _ray_results(fn: Callable[[T], R], tasks: Sequence[T]) -> Iterator[tuple[int, _Outcome[R]]]:
    import ray

    remote = ray.remote(num_cpus=1, max_retries=0)(_call)  # type: ignore[var-annotated]
    fn_ref = ray.put(fn)
    pending = {remote.remote(fn_ref, t): i for i, t in enumerate(tasks)}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            i = pending.pop(ref)
            try:
                yield i, ray.get(ref)
            except Exception as exc:  # the worker itself died (out of memory, a crash)
                yield i, _Outcome(None, f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1:]}", None, 0.0)


# --------------------------------------------------------------------------- process pool


def _pool_results(fn: Callable[[T], R], tasks: Sequence[T], workers: int) -> Iterator[tuple[int, _Outcome[R]]]:
    import multiprocessing as mp

    ctx = mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context("spawn")
    # the workers are forked with SIGINT and SIGTERM blocked, and unblock them once their own
    # handlers are set (_init_worker): a signal can never find one with the parent's handlers
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
        futures: dict[Future[_Outcome[R]], int] = {pool.submit(_call, fn, t): i for i, t in enumerate(tasks)}
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    try:
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                yield i, fut.result()
            except Exception as exc:  # the worker process died (BrokenProcessPool, a pickling error)
                yield i, _Outcome(None, f"{type(exc).__name__}: {exc}", None, 0.0)
    except BaseException:  # Ctrl-C, SIGTERM, or the caller stopped early: end the workers now
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def _stop_pool(pool: ProcessPoolExecutor, grace_s: float = 5.0) -> None:
    """End a pool at once: no new task starts, each worker gets SIGTERM (it removes its
    temporary files and exits), and one that has not gone after ``grace_s`` is killed. The
    tasks that finished have already been returned (their files are in place)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)


# --------------------------------------------------------------------------- the one entry point


def map_tasks(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    *,
    workers: int | None = None,
    ray: RayTarget = None,
    desc: str = "tasks",
    unit: str = "task",
    progress: bool = True,
    describe: Callable[[T], str] = repr,
) -> list[TaskResult[R]]:
    """Run ``fn`` on every task and return the results in input order (see the module docstring).

    :param workers: a local process pool of this many processes (1 or None: serial); with
        ``ray`` and a local cluster, the number of CPUs the cluster is started with.
    :param ray: True / ``"local"`` or an address: run the tasks as Ray tasks (one CPU each).
    :param describe: how a task's input is named in a failure report.
    :raises ParallelError: bad ``workers``, Ray missing or unreachable. A task's own exception is
        never raised: it is in its ``TaskResult``.
    """
    from tqdm import tqdm

    if workers is not None and workers < 1:
        raise ParallelError(f"--workers must be at least 1, got {workers}")
    tasks = list(tasks)
    names = [describe(t) for t in tasks]
    out: list[TaskResult[R] | None] = [None] * len(tasks)
    results: Iterator[tuple[int, _Outcome[R]]]
    if ray:
        ray_init(ray, num_cpus=workers)
        results = _ray_results(fn, tasks)
    elif workers is not None and workers > 1 and len(tasks) > 1:
        results = _pool_results(fn, tasks, min(workers, len(tasks)))
    else:
        results = ((i, _call(fn, t)) for i, t in enumerate(tasks))
    bar = tqdm(total=len(tasks), desc=desc, unit=unit, disable=not progress, leave=False, mininterval=0.5)
    failed = 0
    try:
        for i, o in results:
            out[i] = TaskResult(i, names[i], o.value, o.error, o.traceback, o.seconds)
            failed += o.error is not None
            bar.update(1)
            if failed:
                bar.set_postfix(failed=failed)
    finally:
        bar.close()
        close = getattr(results, "close", None)
        if close is not None:  # interrupted: the pool's generator ends its workers (_stop_pool)
            close()
    return [r for r in out if r is not None]


def failures(results: Sequence[TaskResult[R]], what: str = "task") -> list[str]:
    """One line per failed task: ``walk 3 (input ...) failed: Type: message``."""
    return [f"{what} {r.index} ({r.input}) failed: {r.error}" for r in results if not r.ok]


def report_failures(results: Sequence[TaskResult[R]], what: str = "task") -> int:
    """Print the failures to stderr (tracebacks at debug level); returns how many failed."""
    bad = [r for r in results if not r.ok]
    for line, r in zip(failures(results, what), bad):
        print(f"semtrack: {line}", file=sys.stderr)
        if r.traceback:
            logger.debug("%s %d traceback:\n%s", what, r.index, r.traceback)
    return len(bad)


def add_parallel_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--workers N`` and ``--ray [ADDRESS]`` on an argparse parser (the CLI's spelling)."""
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="run the tasks on a local pool of N processes (default: serially); with --ray, the "
        "CPUs of the local cluster",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const=True,
        default=None,
        metavar="ADDRESS",
        help="run the tasks on Ray (pip install 'semtrack[ray]'): a local cluster, or the running "
        "cluster at ADDRESS (auto, HOST:PORT, ray://HOST:10001)",
    )
