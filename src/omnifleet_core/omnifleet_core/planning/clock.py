"""The clock that planning deadlines are measured on.

Deadlines are absolute readings of :func:`now`, by default ``time.perf_counter()`` (wall-clock seconds).
:func:`use_clock` switches the current context to another monotonic clock, e.g. ``time.process_time``
to bound and measure the CPU time of the planning process on a shared machine (the benchmark's option).
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Callable, Iterator

_clock: ContextVar[Callable[[], float]] = ContextVar('omnifleet_planning_clock', default=time.perf_counter)


def now() -> float:
    """The current reading of the planning clock [s]."""
    return _clock.get()()


@contextmanager
def use_clock(clock: Callable[[], float] | None) -> Iterator[None]:
    """Measure deadlines on ``clock`` (None: leave the current one) inside the ``with`` block."""
    if clock is None:
        yield
        return
    token = _clock.set(clock)
    try:
        yield
    finally:
        _clock.reset(token)


def current_clock() -> Callable[[], float]:
    """The clock function :func:`now` reads in the current context."""
    return _clock.get()
