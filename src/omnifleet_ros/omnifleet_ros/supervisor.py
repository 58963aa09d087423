"""Starting, watching and ending a set of child processes (the launcher's engine; no rclpy).

Each child runs in its own process group; its output lines are echoed with a ``[name]`` prefix.
``stop_all`` ends every child by its pid: SIGINT, then SIGTERM, then SIGKILL after grace periods.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field


@dataclass
class ChildSpec:
    """What to start: a name, the argv and a short description of what it runs."""

    name: str
    argv: list[str]
    what: str = ''
    env: dict | None = None


@dataclass
class Child:
    spec: ChildSpec
    proc: subprocess.Popen
    ready: threading.Event = field(default_factory=threading.Event)
    tail: list[str] = field(default_factory=list)

    @property
    def pid(self) -> int:
        return self.proc.pid


class Supervisor:
    def __init__(self, echo: bool = True, out=sys.stdout):
        self.children: list[Child] = []
        self.echo = echo
        self.out = out
        self._lock = threading.Lock()

    def say(self, text: str) -> None:
        with self._lock:
            print(text, file=self.out, flush=True)

    def start(self, spec: ChildSpec) -> Child:
        proc = subprocess.Popen(spec.argv, env=spec.env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, bufsize=1,
                                start_new_session=True)
        child = Child(spec, proc)
        self.children.append(child)
        threading.Thread(target=self._pump, args=(child,), daemon=True).start()
        self.say(f'[launch] started {spec.name} pid {proc.pid}' + (f' ({spec.what})' if spec.what else ''))
        return child

    def _pump(self, child: Child) -> None:
        assert child.proc.stdout is not None
        for line in child.proc.stdout:
            line = line.rstrip('\n')
            child.tail.append(line)
            del child.tail[:-40]
            if line.endswith(': ready'):
                child.ready.set()
            if self.echo:
                self.say(f'[{child.spec.name}] {line}')
        code = child.proc.wait()
        self.say(f'[launch] {child.spec.name} (pid {child.pid}) exited with code {code}')

    def wait_ready(self, timeout_s: float) -> None:
        """Wait for every child's ``ready`` line; raise naming the first that died or is late."""
        deadline = time.monotonic() + timeout_s
        for child in self.children:
            while not child.ready.wait(0.1):
                if child.proc.poll() is not None:
                    time.sleep(0.2)
                    raise RuntimeError(f'{child.spec.name} exited with code {child.proc.returncode} '
                                       f'before it was ready:\n' + '\n'.join(child.tail))
                if time.monotonic() > deadline:
                    raise TimeoutError(f'{child.spec.name} not ready after {timeout_s} s:\n'
                                       + '\n'.join(child.tail))

    def stop_all(self, grace_s: float = 5.0) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [c for c in self.children if c.proc.poll() is None]
            if not alive:
                return
            for child in alive:
                try:
                    os.killpg(child.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + grace_s
            for child in alive:
                try:
                    child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
