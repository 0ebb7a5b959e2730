"""Progress of the planner's long steps, told to whoever listens (the CLI's progress line).

The planner calls `report(step, done, total)` inside its loops; nothing happens unless a caller
listens with `reporting(listener)`. A context variable rather than a parameter threaded through
every layer: progress is a side channel, never an input of the plan.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

Progress = Callable[[str, int, int], None]
"""listener(step, done, total): `done` of `total` units of the named step (total 0: unknown)."""

_listener: ContextVar[Progress | None] = ContextVar("swathwing_progress", default=None)


def report(step: str, done: int, total: int) -> None:
    """Tell the current listener, if any, that `done` of `total` units of `step` are done."""
    listener = _listener.get()
    if listener is not None:
        listener(step, done, total)


@contextmanager
def reporting(listener: Progress) -> Iterator[None]:
    """Send the planner's progress reports made inside this block to `listener`."""
    token = _listener.set(listener)
    try:
        yield
    finally:
        _listener.reset(token)


@contextmanager
def within(step: str) -> Iterator[None]:
    """Reports made inside this block show as parts of `step` ("step: part")."""
    outer = _listener.get()
    if outer is None:
        yield
        return
    with reporting(lambda part, done, total: outer(f"{step}: {part}", done, total)):
        yield


def quiet() -> None:
    """Send this context's reports nowhere (a worker process forked while a listener listened:
    its reports would write over the parent's progress line)."""
    _listener.set(None)
