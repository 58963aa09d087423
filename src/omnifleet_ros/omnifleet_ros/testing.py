"""Helpers for tests that run real ROS 2 processes: isolated DDS domains and processes ended by pid.

Importable without rclpy. Every test gets its own ROS_DOMAIN_ID and discovery limited to this machine.
Every ``Process`` is also watched for the simulators' collision lines (``new_collision_lines``; the
pytest plugin omnifleet_ros.pytest_collisions fails a test on any it did not expect).
``Process.stop`` ends every process the child started as well, whatever their process group (the
launcher starts each node in a session of its own) and even once the child itself has exited (a
launcher killed in its start-up leaves its nodes running): each ``Process`` marks its child's
environment (``OMNIFLEET_TEST_PROCESS``), which every process started from it inherits.
A domain is claimed with an exclusive lock on a file in the temporary directory, so that test runs in
parallel on one machine (several checkouts, CI beside a developer) never share one: a shared domain
would mix two runs' robot1 topics.
"""
from __future__ import annotations

import collections
import contextlib
import fcntl
import itertools
import os
import tempfile
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from omnifleet_core.sim.contacts import parse_collision_line

_DOMAIN_COUNTER = itertools.count()
_DOMAIN_POOL = range(1, 201)          # ROS 2 domain ids that are safe on Linux go to 232
# Locks of the last domains handed out, held while their tests may still run (a module-scoped
# fixture keeps its domain for the whole module); older ones are released for reuse.
_HELD_DOMAINS: collections.deque = collections.deque()
_HELD_MAX = 16
# Every Process of this interpreter not yet fully checked for collisions (dropped once it has ended
# and its last lines were checked).
_PROCESSES: list = []
MARKER = 'OMNIFLEET_TEST_PROCESS'      # in the environment of a Process's child and its descendants
_MARKS = itertools.count()


def unique_domain_id() -> int:
    """A ROS_DOMAIN_ID in 1..200 that no other test process on this machine holds right now."""
    start = (os.getpid() * 7 + next(_DOMAIN_COUNTER)) % len(_DOMAIN_POOL)
    for k in range(len(_DOMAIN_POOL)):
        domain = _DOMAIN_POOL[(start + k) % len(_DOMAIN_POOL)]
        lock = open(Path(tempfile.gettempdir()) / f'omnifleet-ros-domain-{domain}.lock', 'a')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _HELD_DOMAINS.append(lock)
        while len(_HELD_DOMAINS) > _HELD_MAX:
            _HELD_DOMAINS.popleft().close()
        return domain
    raise RuntimeError(f'every ROS domain id in {_DOMAIN_POOL.start}..{_DOMAIN_POOL.stop - 1} is held '
                       'by another test process on this machine')


@contextlib.contextmanager
def dds_node(name: str):
    """(node, executor): a node in an rclpy context of its own on a domain no other test holds,
    spun by a SingleThreadedExecutor of that context; the context is shut down afterwards."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    try:
        node = rclpy.create_node(name, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        yield node, executor
    finally:
        rclpy.shutdown(context=context)


def ros_env(domain_id: int, **extra: str) -> dict:
    """The environment for a ROS process of a test: this one's, with an isolated DDS domain."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               RMW_IMPLEMENTATION=env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp'),
               PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    env.update(extra)
    return env


class Process:
    """A child process whose output is collected line by line; ended by its pid (process group)."""

    def __init__(self, args: list[str], env: dict | None = None, name: str | None = None,
                 cwd: str | Path | None = None, stdin: bool = False):
        self.name = name or Path(args[0]).name
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self.mark = f'{os.getpid()}.{next(_MARKS)}'
        env = {**(os.environ if env is None else env), MARKER: self.mark}
        self.proc = subprocess.Popen(args, env=env, cwd=cwd, stdout=subprocess.PIPE,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1,
                                     start_new_session=True)
        self.pid = self.proc.pid
        self.collision_cursor = 0           # lines before it were checked for collisions
        _PROCESSES.append(self)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip('\n'))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def output(self) -> str:
        with self._cond:
            return '\n'.join(self.lines)

    def wait_for_line(self, pattern: str, timeout_s: float, start: int = 0) -> re.Match:
        """Wait until a line matches the regex ``pattern``; fail with the output so far."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            index = start
            while True:
                while index < len(self.lines):
                    match = regex.search(self.lines[index])
                    index += 1
                    if match:
                        return match
                if self.proc.poll() is not None and not self._reader.is_alive():
                    raise RuntimeError(f'{self.name} (pid {self.pid}) exited with code '
                                       f'{self.proc.returncode} before printing /{pattern}/:\n'
                                       f'{self.output_tail()}')
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f'{self.name} (pid {self.pid}) did not print /{pattern}/ '
                                       f'within {timeout_s} s:\n{self.output_tail()}')
                self._cond.wait(min(remaining, 0.2))

    def send(self, text: str) -> None:
        """Write ``text`` to the process's stdin (started with ``stdin=True``)."""
        if self.proc.stdin is None:
            raise RuntimeError(f'{self.name} was started without stdin=True')
        self.proc.stdin.write(text)
        self.proc.stdin.flush()

    def output_tail(self, n: int = 60) -> str:
        with self._cond:
            return '\n'.join(self.lines[-n:])

    def wait(self, timeout_s: float) -> int:
        return self.proc.wait(timeout=timeout_s)

    def descendants(self) -> list[int]:
        """The live processes started from the child (its environment's mark), the child too."""
        return marked_processes(self.mark)

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL, each after a grace period of ``timeout_s`` [s] that
        ends when nothing is left: to the child's process group while the child runs (a launcher
        then ends its nodes itself), and to every process started from it that outlives it
        (:meth:`descendants`), until none is left. Returns the child's exit code."""
        signalled: set[int] = set()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.proc.poll() is None:
                targets = [] if sig != signal.SIGKILL else self.descendants()
                try:
                    os.killpg(self.pid, sig)
                except ProcessLookupError:
                    pass
            else:
                targets = self.descendants()
                if not targets and not any(map(is_running, signalled)):
                    break
            signalled.update(targets)
            for pid in targets:
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + timeout_s
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                continue
            # A process that is exiting has no environment left to find it by, but is not gone yet.
            while ((self.descendants() or any(map(is_running, signalled)))
                   and time.monotonic() < deadline):
                time.sleep(0.05)
        self._reader.join(timeout=2.0)
        return self.proc.returncode

    def __enter__(self) -> 'Process':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def is_running(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie (a process that is exiting, its memory and
    environment already released, still is)."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] not in ('Z', 'X')
    except OSError:
        return False


def marked_processes(mark: str) -> list[int]:
    """The pids of the live processes (this user's: /proc) whose environment has
    ``OMNIFLEET_TEST_PROCESS=mark``; zombies have none."""
    tag = f'\0{MARKER}={mark}\0'.encode()
    found = []
    for entry in os.scandir('/proc'):
        if not entry.name.isdigit():
            continue
        try:
            with open(f'/proc/{entry.name}/environ', 'rb') as f:
                if tag in b'\0' + f.read():
                    found.append(int(entry.name))
        except OSError:           # ended meanwhile, or another user's
            continue
    return found


def new_collision_lines() -> list[str]:
    """The collision lines (omnifleet_core.sim.contacts: ``collision: robot2 ran into ...``) that any
    Process printed since the last call (a launcher echoes its simulators' lines)."""
    found = []
    for process in list(_PROCESSES):
        ended = process.proc.poll() is not None and not process._reader.is_alive()
        with process._cond:
            lines = process.lines[process.collision_cursor:]
            process.collision_cursor = len(process.lines)
        found += [f'{process.name}: {line}' for line in lines if parse_collision_line(line)]
        if ended:
            _PROCESSES.remove(process)
    return found


def omnifleet_command(*args: str) -> list[str]:
    """argv running the omnifleet CLI with this interpreter (the workspace must be sourced)."""
    return [sys.executable, '-m', 'omnifleet_ros.cli', *args]


def node_command(module: str, *ros_args: str) -> list[str]:
    """argv running ``omnifleet_ros.<module>`` as a node, with optional ``--ros-args`` arguments."""
    argv = [sys.executable, '-m', f'omnifleet_ros.{module}']
    if ros_args:
        argv += ['--ros-args', *ros_args]
    return argv
