"""Worker processes forked from this one, for planning steps that can run side by side.

A step handed to a worker gives the same result as the step made in turn; the workers only
save time. Forked (they start at once and re-run nothing), so only on Linux, only while this
process runs no other thread (a fork copies no thread, and a lock one held would stay locked)
and never from a worker itself (its cores are taken). Everywhere else `workers` gives None and
the caller does the work in turn.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import pickle
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import BrokenExecutor, Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any, TypeVar

from planner.progress import quiet

T = TypeVar("T")

_in_worker = False
# Set when the steps polling `stopping` in the current pool's workers are no longer wanted;
# made before the pool forks, so that its workers share it.
_stop: Any = None
# The current `Share` (a number) and the next of its items to take from the front and from the
# end of its list, shared likewise.
_ends: Any = None


def _start_worker() -> None:
    """A new worker: no pools of its own, and no progress reports (they would write over the
    parent's progress line)."""
    global _in_worker
    _in_worker = True
    quiet()


def cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@contextmanager
def workers(limit: int) -> Iterator[Executor | None]:
    """Up to `limit` worker processes, at most one per core (None: do the work in turn).

    None on a single core, off Linux, in a process running other threads, in a worker, or
    where processes cannot be started. On leaving, steps not started are dropped and started
    ones waited for, so that no thread or process of the pool outlives the block.
    """
    n = min(limit, cores())
    if (
        n < 1
        or cores() < 2
        or _in_worker
        or not sys.platform.startswith("linux")
        or threading.active_count() > 1
    ):
        yield None
        return
    global _stop, _ends
    context = multiprocessing.get_context("fork")
    try:
        _stop = context.Event()
        _ends = context.Array("i", 3)
        pool = ProcessPoolExecutor(n, context, initializer=_start_worker)
    except (OSError, ValueError):
        yield None
        return
    # The workers fork at the first step: objects made before it are frozen for the garbage
    # collector, which then writes to none of their pages (copied on write) in either process.
    gc.freeze()
    try:
        yield pool
    finally:
        stop_speculation()
        pool.shutdown(wait=True, cancel_futures=True)
        gc.unfreeze()


def stop_speculation() -> None:
    """Tell the steps running in the workers that poll `stopping` to end: not wanted."""
    if _stop is not None:
        _stop.set()


def stopping() -> bool:
    """In a worker: whether the step it runs is no longer wanted (`stop_speculation`)."""
    return _in_worker and _stop is not None and _stop.is_set()


def submit(pool: Executor | None, fn: Callable[..., T], *args: Any, **kwargs: Any) -> Future | None:
    """fn(*args, **kwargs) started in the pool (None without a pool, or if it is broken)."""
    if pool is None:
        return None
    try:
        return pool.submit(fn, *args, **kwargs)
    except (BrokenExecutor, RuntimeError):
        return None


def result(future: Future | None, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """The result of the `submit(pool, fn, *args, **kwargs)` that gave `future`.

    Made here, in turn, if it was never started (no pool, cancelled, not picklable) or its
    worker died.
    """
    if future is not None and not future.cancelled():
        try:
            return future.result()
        except (BrokenExecutor, pickle.PicklingError):
            pass
    return fn(*args, **kwargs)


def taken(future: Future | None) -> Any:
    """The result of a step started in a worker; None if it had not started (it is cancelled),
    failed or its worker died: the caller then makes it, and meets any error itself. Waits for
    a step that is running."""
    if future is None or future.cancel():
        return None
    try:
        return future.result()
    except Exception:  # a speculative step may fail where the caller never goes
        return None


class Share:
    """One result per item: a worker takes the items one at a time from the front
    (there(item)), from when the share is made, while this process takes them from the end
    (here(item)) in `finish`, until they meet. The share made last is the one taken from.

    `there` and `here` must give results the caller treats alike (`here` may skip work it
    knows is not needed). Without a pool, or for what a dying worker took, all `here`.
    """

    def __init__(self, pool: Executor | None, there: Callable[[Any], T], items: Sequence[Any]):
        self.items = list(items)
        self.job = None
        if pool is not None and _ends is not None and len(self.items) > 1:
            with _ends.get_lock():
                _ends[0] += 1
                self.number = _ends[0]
                _ends[1], _ends[2] = 0, len(self.items)
            self.job = submit(pool, _take_front, there, self.items, self.number)

    def finish(self, here: Callable[[Any], T]) -> list[T]:
        """The results, in the items' order."""
        out: dict[int, T] = {}
        while self.job is not None and (k := _take(self.number, front=False)) is not None:
            out[k] = here(self.items[k])
        theirs: dict[int, T] = {}
        if self.job is not None:
            with _ends.get_lock():
                started = _ends[1] > 0
            # a worker that took nothing (still busy before it) is not waited for: it will
            # find nothing left
            theirs = (taken(self.job) or {}) if started else {}
        return [
            out[k] if k in out else theirs[k] if k in theirs else here(x)
            for k, x in enumerate(self.items)
        ]


def _take(number: int, front: bool) -> int | None:
    """The next index of share `number`'s list, from its front or its end (None: all taken,
    or another share made since)."""
    with _ends.get_lock():
        lo, hi = _ends[1], _ends[2]
        if _ends[0] != number or lo >= hi:
            return None
        if front:
            _ends[1] = lo + 1
            return lo
        _ends[2] = hi - 1
        return hi - 1


def _take_front(fn: Callable[[Any], T], items: list[Any], number: int) -> dict[int, T]:
    """In a worker: fn of the items it takes from the front of share `number`'s list."""
    done = {}
    while (k := _take(number, front=True)) is not None:
        done[k] = fn(items[k])
    return done
