"""A reentrant lock granted in the order it was asked for.

``threading.RLock`` is not fair: a thread that releases it and takes it again in a loop (the
simulated boards' loop, sim/mcu.py: BoardLoop) can keep another thread waiting for it (the world
node's publishing tick) for seconds on a loaded machine. ``FairLock`` serves its waiters first come,
first served (a ticket lock), and a thread that holds it may take it again (reentrant).
"""
from __future__ import annotations

import threading


class FairLock:
    def __init__(self):
        self._cond = threading.Condition(threading.Lock())
        self._owner: int | None = None
        self._depth = 0
        self._next_ticket = 0       # the ticket the next new waiter takes
        self._serving = 0           # the ticket whose turn it is

    def acquire(self) -> bool:
        me = threading.get_ident()
        with self._cond:
            if self._owner == me:
                self._depth += 1
                return True
            ticket = self._next_ticket
            self._next_ticket += 1
            while ticket != self._serving:
                self._cond.wait()
            self._owner, self._depth = me, 1
            return True

    def release(self) -> None:
        with self._cond:
            if self._owner != threading.get_ident():
                raise RuntimeError('FairLock.release: not held by this thread')
            self._depth -= 1
            if self._depth == 0:
                self._owner = None
                self._serving += 1
                self._cond.notify_all()

    def __enter__(self) -> 'FairLock':
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
