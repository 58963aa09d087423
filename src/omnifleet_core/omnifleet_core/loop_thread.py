"""A background loop: a daemon thread that runs one pass of a loop body after another until stopped
(the serial link driver's read loop, the simulated boards' loop)."""
from __future__ import annotations

import os
import threading
from typing import Callable


class LoopThread:
    """``priority_boost``: lower the thread's nice value by this much where the process may (root on
    Linux; elsewhere it runs at the process's priority)."""

    def __init__(self, name: str, body: Callable[[], None], join_timeout_s: float = 2.0,
                 priority_boost: int = 0):
        self.name = name
        self.body = body
        self.join_timeout_s = join_timeout_s
        self.priority_boost = priority_boost
        self.running = False
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self.running = True
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Let the current pass end, then the thread (waiting at most ``join_timeout_s``)."""
        self.running = False
        if self._thread is not None:
            self._thread.join(timeout=self.join_timeout_s)
            self._thread = None

    def _run(self) -> None:
        if self.priority_boost:
            try:
                tid = threading.get_native_id()
                os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) - self.priority_boost)
            except (OSError, AttributeError):
                pass        # not permitted (not root) or not Linux: the process's priority
        while self.running:
            self.body()
