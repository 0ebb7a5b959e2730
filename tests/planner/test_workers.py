"""Worker processes: forked only where that is safe, and a step's result whoever makes it."""

from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import Future

import pytest

from planner.workers import (
    Share,
    cores,
    result,
    stop_speculation,
    stopping,
    submit,
    taken,
    workers,
)

FORKS = cores() > 1 and sys.platform.startswith("linux")


def _pool_inside() -> bool:
    with workers(1) as pool:
        return pool is not None


def test_a_pool_where_it_can_fork_and_none_inside_a_worker() -> None:
    with workers(1) as pool:
        assert (pool is not None) == FORKS
        if pool is not None:
            # a worker's cores are taken: its steps run in turn
            assert pool.submit(_pool_inside).result(timeout=30) is False
    with workers(0) as pool:
        assert pool is None


def test_no_pool_while_another_thread_runs() -> None:
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        with workers(1) as pool:
            assert pool is None
    finally:
        stop.set()
        other.join(5)


@pytest.mark.skipif(not FORKS, reason="workers fork on Linux with two cores or more")
def test_result_comes_from_the_worker_or_is_made_here() -> None:
    with workers(1) as pool:
        job = submit(pool, pow, 2, 10)
        assert job is not None
        assert result(job, pow, 2, 10) == 1024
        assert job.done()
    # no pool, a cancelled step, a step the pool can no longer take: made here
    assert submit(None, pow, 2, 3) is None
    assert result(None, pow, 2, 3) == 8
    cancelled: Future = Future()
    cancelled.cancel()
    assert result(cancelled, pow, 3, 2) == 9
    assert submit(pool, pow, 2, 3) is None  # shut down
    assert result(submit(pool, pow, 2, 3), pow, 2, 3) == 8


def _until_stopped(seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if stopping():
            return True
        time.sleep(0.005)
    return False


@pytest.mark.skipif(not FORKS, reason="workers fork on Linux with two cores or more")
def test_a_step_no_longer_wanted_is_told_to_stop() -> None:
    assert not stopping()  # never in the process that made the pool
    with workers(1) as pool:
        job = submit(pool, _until_stopped, 20.0)
        queued = submit(pool, pow, 2, 5)
        time.sleep(0.2)
        stop_speculation()
        assert job.result(timeout=10) is True
        assert taken(queued) in (None, 32)  # cancelled before it started, or its result
    assert not stopping()


def _there(x: int) -> tuple[str, int]:
    time.sleep(0.02)
    return ("there", x * x)


def _here(x: int) -> tuple[str, int]:
    time.sleep(0.02)
    return ("here", x * x)


def test_a_share_splits_the_items_from_both_ends_and_keeps_their_order() -> None:
    items = list(range(12))
    with workers(1) as pool:
        got = Share(pool, _there, items).finish(_here)
    assert [v for _, v in got] == [x * x for x in items]
    who = [w for w, _ in got]
    if FORKS:
        # the worker from the front, this process from the end, meeting once
        k = who.index("here")
        assert who == ["there"] * k + ["here"] * (len(items) - k)
        assert 0 < k < len(items)
    else:
        assert who == ["here"] * len(items)
    assert Share(None, _there, items).finish(_here) == [_here(x) for x in items]
