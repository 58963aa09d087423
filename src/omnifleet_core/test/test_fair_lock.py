"""FairLock: first come, first served, reentrant; a thread looping on it cannot starve another."""
from __future__ import annotations

import threading
import time

import pytest

from omnifleet_core.fair_lock import FairLock


def test_a_looping_holder_cannot_starve_a_waiter():
    lock, stop, waits = FairLock(), threading.Event(), []

    def hog():
        while not stop.is_set():
            with lock:
                time.sleep(0.002)           # holds it most of the time, releases for an instant

    t = threading.Thread(target=hog)
    t.start()
    try:
        time.sleep(0.05)
        for _ in range(20):
            start = time.monotonic()
            with lock:
                waits.append(time.monotonic() - start)
    finally:
        stop.set()
        t.join()
    # Served after at most the hog's current hold (plus scheduling), never after many of them.
    assert max(waits) < 0.1, max(waits)


def test_reentrant_and_only_its_holder_releases_it():
    lock = FairLock()
    with lock:
        with lock:
            pass
        other = []
        t = threading.Thread(target=lambda: other.append(pytest.raises(RuntimeError, lock.release)))
        t.start()
        t.join()
    with lock:                              # free again after the outer release
        pass
