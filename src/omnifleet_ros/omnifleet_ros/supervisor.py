"""Starting, watching, restarting and ending a set of child processes (the launcher's engine; no
rclpy).

Each child runs in its own process group; its output lines are echoed with a ``[name]`` prefix,
and the simulators' collision lines (omnifleet_core/sim/contacts.py) are counted (``collisions``).
Once :meth:`Supervisor.arm` was called (the launcher does at ``ready``), a child that exits is
started again with the same argv, like ``respawn=True`` with ``respawn_delay`` in ROS 2 launch:
:class:`RestartPolicy` sets the delays (doubling from ``delay_s`` up to ``max_delay_s``; a child
that ran ``stable_s`` starts over at ``delay_s``) and the limit (at most ``max_restarts`` within
``window_s``, then it stays down). Every death is logged with its exit code or signal, every restart
with the new pid. ``stop_all`` ends every child by its pid (no restart from its start on): SIGINT
to each, SIGTERM to one still running after its grace (``ChildSpec.stop_grace_s``, else the stop's),
SIGKILL ``kill_after_s`` later, each escalation logged with the child's name (``[launch] recorder
(pid 4242) did not stop within 22 s; killed``, with what its kill loses); once ``hurried()`` is true
(a second signal to the launcher) every child still running gets SIGTERM at once. It returns what was
not clean (empty: every child ended by itself on SIGINT, with code 0 or killed by that SIGINT: a
Python node still importing its modules). ``wait_ready`` gives up as
soon as ``stopped()`` is true (``StopRequested``: a Ctrl-C during the start-up).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from omnifleet_core.sim.contacts import parse_collision_line


@dataclass(frozen=True)
class RestartPolicy:
    """When a dead child is started again (all times in seconds)."""

    respawn: bool = True
    delay_s: float = 0.5           # delay before the first restart
    backoff: float = 2.0           # each further restart in a row waits this much longer
    max_delay_s: float = 8.0
    max_restarts: int = 5          # at most this many restarts within window_s ...
    window_s: float = 60.0         # ... then the child stays down
    stable_s: float = 30.0         # a child that ran this long starts over at delay_s

    def __post_init__(self) -> None:
        for name in ('delay_s', 'max_delay_s', 'window_s', 'stable_s'):
            value = getattr(self, name)
            if not (value >= 0 and value < float('inf')):
                raise ValueError(f'{name}: must be a finite number >= 0 s, got {value}')
        if not self.backoff >= 1.0:
            raise ValueError(f'backoff: must be >= 1, got {self.backoff}')
        if self.max_restarts < 0:
            raise ValueError(f'max_restarts: must be >= 0, got {self.max_restarts}')


class RestartTracker:
    """One child's restart history under a :class:`RestartPolicy` (pure: times are given)."""

    def __init__(self, policy: RestartPolicy):
        self.policy = policy
        self.restarts: list[float] = []    # times of the restarts decided within the window
        self.streak = 0                    # restarts in a row without a stable run between
        self.total = 0

    def on_exit(self, started_s: float, now_s: float) -> tuple[float | None, str]:
        """The child started at ``started_s`` exited at ``now_s``: (delay before its restart [s],
        '') or (None, why it is not restarted)."""
        p = self.policy
        if not p.respawn:
            return None, 'respawn is off'
        self.restarts = [t for t in self.restarts if now_s - t < p.window_s]
        if len(self.restarts) >= p.max_restarts:
            return None, (f'it was restarted {len(self.restarts)} times within {p.window_s:g} s '
                          f'(limit {p.max_restarts})')
        if now_s - started_s >= p.stable_s:
            self.streak = 0
        delay = min(p.max_delay_s, p.delay_s * p.backoff ** self.streak)
        self.streak += 1
        self.total += 1
        self.restarts.append(now_s)
        return delay, ''


def describe_exit(code: int) -> str:
    """'exited with code 1' or 'killed by SIGKILL' (Popen's negative return codes are signals)."""
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exited with code {code}'


KILL_AFTER_S = 2.0        # from SIGTERM to SIGKILL of a child that did not stop within its grace


class StopRequested(Exception):
    """A stop was asked for (a signal to the launcher) while waiting for the children."""


@dataclass
class ChildSpec:
    """What to start: a name, the argv and a short description of what it runs; ``stop_grace_s``:
    its time to end after SIGINT (None: the stop's default), ``lost_if_killed``: what a SIGKILL of
    it loses (said in the kill's log line)."""

    name: str
    argv: list[str]
    what: str = ''
    env: dict | None = None
    stop_grace_s: float | None = None
    lost_if_killed: str = ''


@dataclass
class Child:
    spec: ChildSpec
    proc: subprocess.Popen
    ready: threading.Event = field(default_factory=threading.Event)
    tail: list[str] = field(default_factory=list)
    started_s: float = field(default_factory=time.monotonic)
    tracker: RestartTracker | None = None
    restarting: bool = False         # dead, and a restart is pending
    gave_up: str = ''                # why it stays down
    watcher: threading.Thread | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid


class Supervisor:
    def __init__(self, echo: bool = True, out=sys.stdout, policy: RestartPolicy = RestartPolicy()):
        self.children: list[Child] = []
        self.echo = echo
        self.out = out
        self.policy = policy
        self._lock = threading.Lock()       # the children's state
        self._out_lock = threading.Lock()   # whole lines on out (a blocked out holds only this one)
        self._armed = False
        self._stopping = threading.Event()
        self.collisions = 0             # collision lines the children printed

    def say(self, text: str) -> None:
        with self._out_lock:
            print(text, file=self.out, flush=True)

    def _popen(self, spec: ChildSpec) -> subprocess.Popen:
        return subprocess.Popen(spec.argv, env=spec.env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, bufsize=1,
                                start_new_session=True)

    def start(self, spec: ChildSpec) -> Child:
        child = Child(spec, self._popen(spec), tracker=RestartTracker(self.policy))
        self.children.append(child)
        child.watcher = threading.Thread(target=self._watch, args=(child,), daemon=True)
        child.watcher.start()
        self.say(f'[launch] started {spec.name} pid {child.pid}' + (f' ({spec.what})' if spec.what else ''))
        return child

    def arm(self) -> None:
        """From now on a child that exits is restarted (under the policy)."""
        self._armed = True

    def _pump(self, child: Child) -> int:
        proc = child.proc
        assert proc.stdout is not None
        for line in proc.stdout:
            line = line.rstrip('\n')
            child.tail.append(line)
            del child.tail[:-40]
            if line.endswith(': ready'):
                child.ready.set()
            elif parse_collision_line(line):
                with self._lock:
                    self.collisions += 1
            if self.echo:
                self.say(f'[{child.spec.name}] {line}')
        return proc.wait()

    def _watch(self, child: Child) -> None:
        while True:
            code = self._pump(child)
            why = describe_exit(code)
            if self._stopping.is_set():
                self.say(f'[launch] {child.spec.name} (pid {child.pid}) {why}')
                return
            if not self._armed:
                self.say(f'[launch] {child.spec.name} (pid {child.pid}) {why}')
                child.gave_up = 'it died during start-up'
                return
            delay, reason = child.tracker.on_exit(child.started_s, time.monotonic())
            if delay is None:
                child.gave_up = reason
                self.say(f'[launch] {child.spec.name} (pid {child.pid}) {why}; not restarted: '
                         f'{reason}')
                return
            child.restarting = True
            self.say(f'[launch] {child.spec.name} (pid {child.pid}) {why}; restarting it in '
                     f'{delay:.1f} s (restart {child.tracker.total})')
            if self._stopping.wait(delay):
                child.restarting = False
                return
            with self._lock:
                if self._stopping.is_set():
                    child.restarting = False
                    return
                child.ready.clear()
                child.proc = self._popen(child.spec)
                child.started_s = time.monotonic()
                child.restarting = False
            self.say(f'[launch] restarted {child.spec.name} pid {child.pid} '
                     f'(restart {child.tracker.total})')

    def all_down(self) -> bool:
        """Every child has exited and none will be restarted."""
        return all(c.proc.poll() is not None and not c.restarting and (c.gave_up or not self._armed)
                   for c in self.children)

    def wait_ready(self, timeout_s: float, stopped: Callable[[], bool] = lambda: False) -> None:
        """Wait for every child's ``ready`` line; raise naming the first that died or is late, or
        StopRequested once ``stopped()`` is true (checked every 0.1 s)."""
        deadline = time.monotonic() + timeout_s
        for child in self.children:
            while not child.ready.wait(0.1):
                if stopped():
                    raise StopRequested(f'waiting for {child.spec.name} to be ready')
                if child.proc.poll() is not None:
                    time.sleep(0.2)
                    raise RuntimeError(f'{child.spec.name} exited with code {child.proc.returncode} '
                                       f'before it was ready:\n' + '\n'.join(child.tail))
                if time.monotonic() > deadline:
                    raise TimeoutError(f'{child.spec.name} not ready after {timeout_s} s:\n'
                                       + '\n'.join(child.tail))

    def _signal(self, child: Child, sig: signal.Signals) -> None:
        try:
            os.killpg(child.pid, sig)
        except ProcessLookupError:
            pass

    def stop_all(self, grace_s: float = 5.0, kill_after_s: float = KILL_AFTER_S,
                 hurried: Callable[[], bool] = lambda: False) -> list[str]:
        """End every child (see the module docstring); returns what was not clean, one entry per
        child ('navigate_server[robot1] killed after 7.0 s'), empty if every child ended by itself
        on SIGINT (code 0, or killed by it). Takes at most the longest grace + 2 ``kill_after_s`` (a child that
        outlives its SIGKILL that long, in uninterruptible sleep, is left) + 1 s for the last exit
        lines."""
        with self._lock:
            self._stopping.set()
        start = time.monotonic()
        stopping = [c for c in self.children if c.proc.poll() is None]
        grace = {id(c): grace_s if c.spec.stop_grace_s is None else c.spec.stop_grace_s
                 for c in stopping}
        termed: dict[int, float] = {}     # id(child) -> when it got SIGTERM
        killed: dict[int, float] = {}     # id(child) -> when it got SIGKILL
        for child in stopping:
            self._signal(child, signal.SIGINT)
        while True:
            now = time.monotonic()
            alive = [c for c in stopping if c.proc.poll() is None
                     and now - killed.get(id(c), now) < kill_after_s]
            if not alive:
                break
            hurry = hurried()
            for child in alive:
                key = id(child)
                if key not in termed and (hurry or now - start >= grace[key]):
                    termed[key] = now
                    why = ('a second signal to the launcher' if now - start < grace[key]
                           else f'it did not stop within {grace[key]:g} s')
                    self.say(f'[launch] {child.spec.name} (pid {child.pid}): SIGTERM ({why})')
                    self._signal(child, signal.SIGTERM)
                elif key in termed and key not in killed and now - termed[key] >= kill_after_s:
                    killed[key] = now
                    lost = f': {child.spec.lost_if_killed}' if child.spec.lost_if_killed else ''
                    self.say(f'[launch] {child.spec.name} (pid {child.pid}) did not stop within '
                             f'{now - start:.1f} s; killed{lost}')
                    self._signal(child, signal.SIGKILL)
            time.sleep(0.05)
        lines_by = time.monotonic() + 1.0
        for child in stopping:            # their exit lines (the watchers print them)
            if child.watcher is not None:
                child.watcher.join(timeout=max(0.0, lines_by - time.monotonic()))
        problems = []
        for child in stopping:
            key, code = id(child), child.proc.poll()
            if key in killed:
                problems.append(f'{child.spec.name} killed after {killed[key] - start:.1f} s'
                                + ('' if code is not None else ', and still running'))
            elif key in termed:
                problems.append(f'{child.spec.name} ended on SIGTERM ({describe_exit(code)})')
            elif code not in (0, -signal.SIGINT):
                problems.append(f'{child.spec.name} {describe_exit(code)}')
        return problems
