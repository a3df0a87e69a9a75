"""``map_unordered``'s ``stop``: a call cancelled from another thread ends within seconds,
its worker processes gone, nothing retried; unset, it changes nothing."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from chronoception.executor import Cancelled, map_unordered


def _sleeper(folder: Path) -> Callable[[int], int]:
    """A task that leaves its process id in ``folder``, then sleeps a minute."""

    def task(i: int) -> int:
        (folder / str(os.getpid())).touch()
        time.sleep(60)
        return i

    return task


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _stop_when_busy(stop: threading.Event, folder: Path, n: int, stopped: list[float]) -> None:
    """Set ``stop`` once ``n`` workers run a task (left their ids in ``folder``)."""
    deadline = time.monotonic() + 60
    while len(list(folder.iterdir())) < n and time.monotonic() < deadline:
        time.sleep(0.05)
    stopped.append(time.monotonic())
    stop.set()


@pytest.mark.parametrize(("engine", "within_s"), [("local", 5.0), ("dask", 15.0)])
def test_stop_ends_the_call_and_its_worker_processes(
    tmp_path: Path, engine: str, within_s: float
) -> None:
    # a Dask LocalCluster's nanny kills a worker busy on a task after 4 s
    stop, stopped = threading.Event(), []
    setter = threading.Thread(target=_stop_when_busy, args=(stop, tmp_path, 2, stopped))
    setter.start()
    got = []
    with pytest.raises(Cancelled, match="4 of 4 tasks"):
        for pair in map_unordered(
            _sleeper(tmp_path), [0, 1, 2, 3], engine=engine, workers=2, stop=stop
        ):
            got.append(pair)
    ended = time.monotonic()
    setter.join()
    assert got == []
    assert ended - stopped[0] < within_s
    pids = [int(p.name) for p in tmp_path.iterdir()]
    assert len(pids) == 2  # nothing retried on new workers
    assert not any(_alive(pid) for pid in pids)


def test_the_next_call_runs_on_a_fresh_pool_and_an_unset_stop_changes_nothing(
    tmp_path: Path,
) -> None:
    stop, stopped = threading.Event(), []
    setter = threading.Thread(target=_stop_when_busy, args=(stop, tmp_path, 2, stopped))
    setter.start()
    with pytest.raises(Cancelled):
        list(map_unordered(_sleeper(tmp_path), [0, 1], workers=2, stop=stop))
    setter.join()
    items = list(range(6))
    expected = {i: i * i for i in items}
    assert dict(map_unordered(lambda i: i * i, items, workers=2)) == expected
    assert dict(map_unordered(lambda i: i * i, items, workers=2, stop=threading.Event())) == (
        expected
    )


def test_a_stop_set_before_the_call_runs_nothing(tmp_path: Path) -> None:
    stop = threading.Event()
    stop.set()
    with pytest.raises(Cancelled, match="3 of 3 tasks"):
        list(map_unordered(_sleeper(tmp_path), [0, 1, 2], workers=2, stop=stop))
    assert list(tmp_path.iterdir()) == []


def test_one_worker_stops_after_the_running_task() -> None:
    """One worker runs the tasks in this process: nothing kills the running task, and
    the call stops when it ends, running no other."""
    stop, ran = threading.Event(), []

    def task(i: int) -> int:
        ran.append(i)
        stop.set()  # as if set by another thread while the task runs
        return i

    with pytest.raises(Cancelled):
        list(map_unordered(task, [0, 1, 2], workers=1, stop=stop))
    assert ran == [0]


def _keeps_memory(i: int) -> int:
    """A task whose worker keeps 320 MB after its second task (as a cache would), once."""
    import sys

    import numpy as np

    calls = getattr(sys, "_chronoception_test_calls", 0) + 1
    sys._chronoception_test_calls = calls  # type: ignore[attr-defined]
    if calls == 2:
        sys._chronoception_test_kept = np.ones(320 * 2**20 // 8)  # type: ignore[attr-defined]
    time.sleep(1.1)  # loky measures a worker's memory at most once a second
    return i


def test_a_worker_that_keeps_memory_is_not_restarted_with_a_warning() -> None:
    # loky's default: a worker grown by 300 MB since its first task is a "memory leak",
    # restarted with a UserWarning while tasks wait (it happened in this suite)
    import warnings

    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor(reuse=True).shutdown(wait=True, kill_workers=True)  # fresh workers
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = sorted(i for i, _ in map_unordered(_keeps_memory, list(range(8)), workers=2))
    assert got == list(range(8))
    assert not [w for w in caught if "worker stopped" in str(w.message)]
    get_reusable_executor(reuse=True).shutdown(wait=True, kill_workers=True)  # free the 640 MB
