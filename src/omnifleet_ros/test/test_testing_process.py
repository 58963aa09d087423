"""omnifleet_ros.testing.Process.stop ends what its child started, in other sessions too and after
the child itself exited (a launcher killed in its start-up leaves its nodes running)."""
from __future__ import annotations

import sys
import textwrap
import time

from omnifleet_ros.testing import Process, is_running

# A launcher in miniature: starts a node in a session of its own, as omnifleet_ros.supervisor does,
# says its pid, then waits or exits as told.
LAUNCHER = textwrap.dedent('''
    import subprocess, sys, time
    node = subprocess.Popen([sys.executable, '-c', sys.argv[1]], start_new_session=True)
    print(f'node pid {node.pid}', flush=True)
    if sys.argv[2] == 'stay':
        time.sleep(600)
''')
SLEEPER = 'import time; time.sleep(600)'
STUBBORN = ('import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); '
            'signal.signal(signal.SIGTERM, signal.SIG_IGN); print("stubborn", flush=True); '
            'time.sleep(600)')


def _node(launcher: Process) -> int:
    node = int(launcher.wait_for_line(r'node pid (\d+)', 30).group(1))
    assert is_running(node)
    return node


def test_stop_ends_the_node_of_a_launcher_that_exited():
    launcher = Process([sys.executable, '-c', LAUNCHER, SLEEPER, 'exit'], name='launcher')
    try:
        node = _node(launcher)
        assert launcher.wait(30) == 0                 # the launcher is gone, its node is not
        assert is_running(node) and launcher.descendants() == [node]
    finally:
        launcher.stop(timeout_s=5)
    assert not is_running(node)
    assert launcher.descendants() == []


def test_stop_ends_a_node_that_ignores_sigint_and_sigterm_with_sigkill():
    launcher = Process([sys.executable, '-c', LAUNCHER, STUBBORN, 'stay'], name='launcher')
    try:
        node = _node(launcher)
        launcher.wait_for_line('stubborn', 30)        # its handlers are set
        assert sorted(launcher.descendants()) == sorted([launcher.pid, node])
    finally:
        started = time.monotonic()
        launcher.stop(timeout_s=0.5)
    assert not is_running(node) and not is_running(launcher.pid)
    # The launcher ends on SIGINT; the node outlives SIGINT's and SIGTERM's grace (0.5 s each).
    assert time.monotonic() - started < 5.0
