"""rclpy's EventsExecutor without its busy loop on waiting coroutines.

rclpy's ``EventsExecutor`` (rclpy.experimental, C++) re-posts a task that is not done straight back
onto its event queue, so while any coroutine waits (an action server's execute callback for the
whole length of a goal, a fleet mission awaiting its robots) the process spins a core at 100 %
(measured: 2.0 s of CPU in 4 s for one task awaiting a Future; a navigate server with 10 robots
driving took 65-76 % of a core instead of about 10 %). Its own source says so ("it's unclear how a
task that needs to wait a while can avoid either blocking or spinning").

:class:`PolledTasksEventsExecutor` keeps the C++ event handling (subscriptions, timers, services,
action waitables) and runs the tasks itself: ``create_task`` queues the task; :meth:`run_tasks`
(called by the spin loop after each event) runs new tasks at once and resumes the waiting ones at
most every ``poll_s`` (5 ms). A coroutine therefore continues at most about ``poll_s`` after what it
awaits completes (spin_once wakes at least every ``poll_s`` too), at the cost of one generator step
per waiting task per poll.

Second, the C++ executor runs every action event (a feedback message, a goal status, a goal request)
through ``asyncio.run(waitable.execute(data))``: a new asyncio event loop per message, 180 us of CPU
each (measured), which for a fleet planner taking 50 robots' 20 Hz navigate feedback is a fifth of a
core. Those ``execute`` coroutines never suspend (they cannot: the executor is blocked inside the
call), so the executor here is built with :func:`run_to_completion` in place of ``asyncio.run`` (the
C++ constructor looks the function up once; ``asyncio.run`` itself is restored at once), which steps
the coroutine to its end in under 1 us.
"""
from __future__ import annotations

import asyncio
import faulthandler
import time

from rclpy.task import Task

try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    _Base = getattr(_rclpy, 'EventsExecutor', None)
except ImportError:          # an rclpy without the C++ implementation module
    _Base = None

POLL_S = 0.005


def events_executor_available() -> bool:
    return _Base is not None


def run_to_completion(coroutine):
    """Run a coroutine that does not suspend and return its value (see the module docstring)."""
    try:
        coroutine.send(None)
    except StopIteration as stop:
        return stop.value
    coroutine.close()
    raise RuntimeError('an action waitable\'s execute() suspended; it must run to completion '
                       'inside the executor\'s callback')


if _Base is not None:
    class PolledTasksEventsExecutor(_Base):
        """The EventsExecutor whose tasks are run by :meth:`run_tasks` instead of busy re-posting."""

        def __init__(self, context=None, poll_s: float = POLL_S):
            import rclpy
            context = context if context is not None else rclpy.get_default_context()
            original, asyncio.run = asyncio.run, run_to_completion
            try:
                super().__init__(context)          # captures asyncio.run: ours
            finally:
                asyncio.run = original
            faulthandler.enable()           # as rclpy.experimental.EventsExecutor does
            context.on_shutdown(self.wake)
            self.poll_s = poll_s
            self._new: list[Task] = []
            self._waiting: list[Task] = []
            self._last_poll = time.monotonic()

        def create_task(self, callback, *args, **kwargs) -> Task:
            task = Task(callback, args, kwargs, executor=self)
            self._new.append(task)
            return task

        @property
        def pending_tasks(self) -> int:
            return len(self._new) + len(self._waiting)

        def run_tasks(self) -> None:
            """Run the new tasks, and the waiting ones when ``poll_s`` has passed; a task that ended
            with an exception raises it here (after the others ran), as rclpy's executors do."""
            now = time.monotonic()
            poll = now - self._last_poll >= self.poll_s
            failed = None
            while self._new or poll:
                batch, self._new = self._new, []
                if poll:
                    batch = self._waiting + batch
                    self._waiting = []
                    self._last_poll = now
                    poll = False
                for task in batch:
                    task()
                    if not task.done():
                        self._waiting.append(task)
                    elif task.exception() is not None and failed is None:
                        failed = task.exception()
            if failed is not None:
                raise failed

        def spin_once(self, timeout_sec: float | None = None) -> None:
            """One event (or up to ``timeout_sec``, capped at ``poll_s`` while tasks wait), then the
            tasks."""
            if self._waiting or self._new:
                timeout_sec = self.poll_s if timeout_sec is None else min(timeout_sec, self.poll_s)
            super().spin_once(timeout_sec)
            self.run_tasks()
else:
    PolledTasksEventsExecutor = None
