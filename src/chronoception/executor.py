"""Run independent tasks on a local process pool (joblib/loky) or on Dask, the same way.

:func:`map_unordered` is the one code path of every engine and of every stage that runs
independent tasks (the sweeps, fits and recovery of :mod:`chronoception.engines`, the
training runs of ``reproduce``): it calls ``fn(item)`` for each item in worker processes
and yields ``(index, result)`` as tasks finish, in any order. The caller commits each
result as it arrives, so nothing depends on completion order: the same items give the
same results whatever the engine or the number of workers. It imports no other module of
the package, so any stage may use it.

* ``"local"`` (default): a joblib ``loky`` pool of ``workers`` processes. If a worker
  process dies (killed, out of memory, segfault), the pool breaks; the unfinished tasks
  are submitted again to a fresh pool, up to ``retries`` times without progress.
* ``"dask"``: ``dask.distributed`` - the scheduler at ``scheduler`` (``tcp://host:8786``),
  or a ``LocalCluster`` of ``workers`` single-threaded worker processes when none is
  given. Tasks of a worker that dies are rescheduled by Dask itself (up to
  ``distributed.scheduler.allowed-failures`` times), and failed tasks are retried
  ``retries`` times.

A ``stop`` event (:class:`threading.Event`) set by another thread cancels the call: the
generator raises :class:`Cancelled` within seconds, the local pool's worker processes
killed (or the Dask futures cancelled and a ``LocalCluster`` closed), and nothing is
retried. ``reproduce`` sets it on its background training when another stage fails, so
that the error leaves no training running behind it.

Workers run single-threaded numerics (OMP/MKL/OpenBLAS threads = 1), and the local Dask
cluster does not export ``MALLOC_TRIM_THRESHOLD_=65536`` (Dask's default, which made
these numpy-heavy tasks about 2x slower here).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, Literal, TypeVar

__all__ = ["ENGINES", "Cancelled", "Engine", "WorkerDied", "dask_worker_config", "map_unordered"]

T = TypeVar("T")
R = TypeVar("R")

Engine = Literal["local", "dask"]
ENGINES: tuple[str, ...] = ("local", "dask")

#: how often (seconds) a running call looks at its ``stop`` event
_STOP_POLL_S = 0.05

#: Dask configuration for our workers (see the module docstring).
_DASK_CONFIG: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}


class WorkerDied(RuntimeError):
    """A worker process died on the same tasks more often than ``retries`` allows."""


class Cancelled(RuntimeError):
    """The ``stop`` event of :func:`map_unordered` was set before every task finished."""


def dask_worker_config() -> dict[str, Any]:
    """The ``dask.config`` settings the engine applies to the workers it starts."""
    return dict(_DASK_CONFIG)


#: loky restarts a worker whose memory grew by 300 MB since its first task, warning "A
#: worker stopped while some jobs were given to the executor ... memory leak". Our tasks
#: keep what they should (compiled kernels, MuJoCo scenes, fixed layouts) and one robot
#: calibration peaks near 1 GB, which the allocator need not give back: no leak, but a
#: warning in normal use and a cold restart. The limit is raised in the worker, to this.
WORKER_MEMORY_GROWTH_BYTES = 4 * 2**30


def _call(fn: Callable[[T], R], index: int, item: T) -> tuple[int, R]:
    # in a loky worker its executor module is loaded, and its loop reads this global after
    # each task; elsewhere (this process, a Dask worker) nothing reads it
    loky: Any = sys.modules.get("joblib.externals.loky.process_executor")
    limit = getattr(loky, "_MAX_MEMORY_LEAK_SIZE", None)
    if isinstance(limit, int) and limit < WORKER_MEMORY_GROWTH_BYTES:
        loky._MAX_MEMORY_LEAK_SIZE = WORKER_MEMORY_GROWTH_BYTES
    return index, fn(item)


def _single_threaded() -> None:
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")


def _stopped(stop: threading.Event | None) -> bool:
    return stop is not None and stop.is_set()


def _cancelled(n_unfinished: int, n_items: int) -> Cancelled:
    return Cancelled(f"stopped with {n_unfinished} of {n_items} tasks unfinished")


@contextmanager
def _on_stop(stop: threading.Event | None, action: Callable[[], None]) -> Iterator[None]:
    """Call ``action`` from a watcher thread if ``stop`` is set while the block runs.

    The thread that runs the block is blocked in the engine, waiting for the next result;
    the watcher's ``action`` (killing the pool, cancelling the futures) is what wakes it.
    On leaving the block the watcher has ended, its ``action`` done if it began.
    """
    if stop is None:
        yield
        return
    left = threading.Event()

    def watch() -> None:
        while not left.is_set():
            if stop.wait(_STOP_POLL_S):
                action()
                return

    watcher = threading.Thread(target=watch, name="map_unordered-stop", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        left.set()
        watcher.join()


def _kill_local_pool() -> None:
    """Kill the worker processes of the loky pool that joblib's ``loky`` backend runs on.

    joblib runs every ``loky`` call on loky's process-wide reusable executor, so that one
    is this call's pool (its tasks are dispatched before the watcher starts). Killing it
    fails the running tasks at once (joblib then raises); joblib's next call starts a
    fresh pool. ``reuse=True`` returns the executor as it is, whatever its settings; if
    it had broken meanwhile, the one returned is new, unused, and is shut down alike.
    """
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor(reuse=True).shutdown(wait=True, kill_workers=True)


def map_unordered(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    engine: str = "local",
    workers: int = 2,
    scheduler: str | None = None,
    retries: int = 2,
    stop: threading.Event | None = None,
) -> Iterator[tuple[int, R]]:
    """Yield ``(i, fn(items[i]))`` for every item, as the tasks finish.

    Parameters
    ----------
    fn
        A picklable function of one item (module-level, or a closure: cloudpickle).
    items
        The task inputs.
    engine
        ``"local"`` (joblib/loky processes) or ``"dask"`` (``dask.distributed``).
    workers
        Worker processes of the local pool or of the Dask ``LocalCluster``.
    scheduler
        Address of a running Dask scheduler (``engine="dask"`` only); None starts a
        ``LocalCluster``.
    retries
        How many times tasks are resubmitted after worker deaths (local) or failures (Dask).
    stop
        Set from another thread to cancel the call: the generator then raises
        :class:`Cancelled` within seconds and retries nothing. Local engine: the
        pool's worker processes are killed before it raises; the pool is joblib's
        process-wide loky executor, so other joblib ``loky`` work running in this process
        at that moment fails too. Dask: the futures are cancelled and a ``LocalCluster``
        closed (its nanny kills a worker busy on a task after a few seconds); tasks
        already running on the workers of a given ``scheduler`` finish there (Dask cannot
        interrupt them), their results dropped. Set after the last
        result was yielded, it changes nothing. One local worker runs the tasks in this
        process (joblib's sequential backend), which nothing kills: the call then stops
        when the running task ends.

    Raises
    ------
    WorkerDied
        Local engine: worker processes died more than ``retries`` times in a row.
    Cancelled
        ``stop`` was set before every task finished.
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose one of: {', '.join(ENGINES)}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if scheduler is not None and engine != "dask":
        raise ValueError("a scheduler address needs engine 'dask'")
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    if not items:
        return iter(())
    if engine == "local":
        return _map_local(fn, items, workers, retries, stop)
    return _map_dask(fn, items, workers, scheduler, retries, stop)


def _map_local(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int,
    retries: int,
    stop: threading.Event | None,
) -> Iterator[tuple[int, R]]:
    from joblib import Parallel, delayed
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    _single_threaded()
    pending = list(range(len(items)))
    failures = 0
    while pending:
        if _stopped(stop):
            raise _cancelled(len(pending), len(items))
        done: set[int] = set()
        try:
            parallel = Parallel(n_jobs=workers, backend="loky", return_as="generator_unordered")
            outputs = parallel(delayed(_call)(fn, i, items[i]) for i in pending)
            # watched from here on: the tasks are on the pool that _kill_local_pool kills
            # (one worker has no pool: joblib runs the tasks in this process)
            with _on_stop(stop if workers > 1 else None, _kill_local_pool):
                for index, result in outputs:
                    # in this process, nothing kills a task: stop between two
                    if _stopped(stop):
                        raise _cancelled(len(pending) - len(done), len(items))
                    done.add(index)
                    yield index, result
        except Cancelled:
            raise
        except Exception as error:
            # a killed pool fails its tasks (joblib raises RuntimeError or
            # TerminatedWorkerError): after a stop, that is the cancellation
            if _stopped(stop):
                raise _cancelled(len(pending) - len(done), len(items)) from error
            if not isinstance(error, TerminatedWorkerError):
                raise
            failures = 0 if done else failures + 1
            if failures > retries:
                raise WorkerDied(
                    f"a worker process died {failures} times in a row without finishing a "
                    f"task ({len(pending) - len(done)} unfinished): {error}"
                ) from error
        pending = [i for i in pending if i not in done]


def _map_dask(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int,
    scheduler: str | None,
    retries: int,
    stop: threading.Event | None,
) -> Iterator[tuple[int, R]]:
    import dask
    from distributed import Client, LocalCluster, as_completed
    from distributed.client import FutureCancelledError

    with dask.config.set(_DASK_CONFIG):
        if scheduler is None:
            cluster: LocalCluster | None = LocalCluster(  # type: ignore[no-untyped-call]
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                env={"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
            )
            client = Client(cluster)  # type: ignore[no-untyped-call]
        else:
            cluster = None
            client = Client(scheduler)  # type: ignore[no-untyped-call]
    n_done = 0
    try:
        futures = [
            client.submit(_call, fn, i, item, pure=False, retries=retries)
            for i, item in enumerate(items)
        ]
        finished = as_completed(futures)  # type: ignore[no-untyped-call]

        def cancel() -> None:
            client.cancel([f for f in futures if not f.done()])  # type: ignore[no-untyped-call]

        # cancelled futures count as finished: cancelling them wakes the loop below
        with _on_stop(stop, cancel):
            for future in finished:
                if _stopped(stop):
                    raise _cancelled(len(items) - n_done, len(items))
                index, result = future.result()
                future.release()
                n_done += 1
                yield index, result
    except Cancelled:
        raise
    except (Exception, FutureCancelledError) as error:
        if _stopped(stop):
            raise _cancelled(len(items) - n_done, len(items)) from error
        raise
    finally:
        client.close()  # type: ignore[no-untyped-call]
        if cluster is not None:
            cluster.close()
