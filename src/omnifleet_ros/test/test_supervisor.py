"""The launcher's supervision without ROS: the restart policy (delays, back-off, limit) as a pure
function of times, and the Supervisor restarting real (non-ROS) child processes."""
from __future__ import annotations

import io
import os
import re
import signal
import sys
import time

import pytest

from omnifleet_ros.supervisor import (ChildSpec, RestartPolicy, RestartTracker, Supervisor,
                                      describe_exit)


def test_delays_double_up_to_the_maximum_then_the_limit_stops_restarts():
    policy = RestartPolicy(delay_s=0.5, backoff=2.0, max_delay_s=3.0, max_restarts=4, window_s=60.0,
                           stable_s=30.0)
    tracker = RestartTracker(policy)
    delays = []
    t = 0.0
    for _ in range(4):
        delay, why = tracker.on_exit(started_s=t, now_s=t + 1.0)    # died 1 s after its start
        assert why == ''
        delays.append(delay)
        t += 1.0 + delay
    assert delays == [0.5, 1.0, 2.0, 3.0]
    delay, why = tracker.on_exit(started_s=t, now_s=t + 1.0)
    assert delay is None and 'restarted 4 times within 60 s (limit 4)' in why


def test_a_stable_run_resets_the_back_off_and_old_restarts_leave_the_window():
    policy = RestartPolicy(delay_s=0.5, max_restarts=2, window_s=10.0, stable_s=5.0)
    tracker = RestartTracker(policy)
    assert tracker.on_exit(0.0, 1.0) == (0.5, '')
    assert tracker.on_exit(1.5, 2.0) == (1.0, '')
    assert tracker.on_exit(2.0, 3.0)[0] is None            # 2 restarts within 10 s: the limit
    tracker = RestartTracker(policy)
    assert tracker.on_exit(0.0, 1.0) == (0.5, '')
    assert tracker.on_exit(1.5, 2.0) == (1.0, '')
    assert tracker.on_exit(2.0, 20.0) == (0.5, '')         # ran 18 s: stable; the old ones expired


def test_no_respawn_never_restarts():
    assert RestartTracker(RestartPolicy(respawn=False)).on_exit(0.0, 100.0) == (None, 'respawn is off')


@pytest.mark.parametrize('field, value', [('delay_s', -1.0), ('max_delay_s', float('inf')),
                                          ('backoff', 0.5), ('max_restarts', -1)])
def test_bad_policies_are_refused_by_field(field, value):
    with pytest.raises(ValueError, match=field):
        RestartPolicy(**{field: value})


def test_exit_descriptions_name_the_signal():
    assert describe_exit(-9) == 'killed by SIGKILL'
    assert describe_exit(-11) == 'killed by SIGSEGV'
    assert describe_exit(1) == 'exited with code 1'


CHILD = ("import sys, time; print('child: ready', flush=True); "
         "time.sleep(float(sys.argv[1])); sys.exit(int(sys.argv[2]))")


def _wait_for(out: io.StringIO, pattern: str, timeout_s: float) -> re.Match:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = re.search(pattern, out.getvalue())
        if m:
            return m
        time.sleep(0.02)
    raise TimeoutError(f'/{pattern}/ not in:\n{out.getvalue()}')


def test_a_killed_child_is_restarted_with_a_new_pid_and_the_reason_logged():
    out = io.StringIO()
    sup = Supervisor(out=out, policy=RestartPolicy(delay_s=0.1, max_restarts=2, window_s=60.0))
    try:
        child = sup.start(ChildSpec('sleeper', [sys.executable, '-c', CHILD, '60', '0']))
        sup.wait_ready(10.0)
        sup.arm()
        first = child.pid
        os.kill(first, signal.SIGKILL)
        m = _wait_for(out, r'restarted sleeper pid (\d+) \(restart 1\)', 10.0)
        assert int(m.group(1)) != first and child.pid == int(m.group(1))
        assert f'sleeper (pid {first}) killed by SIGKILL; restarting it in 0.1 s' in out.getvalue()
        assert child.ready.wait(10.0)
        os.kill(child.pid, signal.SIGKILL)
        _wait_for(out, r'restarted sleeper pid \d+ \(restart 2\)', 10.0)
        os.kill(child.pid, signal.SIGKILL)
        _wait_for(out, r'not restarted: it was restarted 2 times within 60 s \(limit 2\)', 10.0)
        deadline = time.monotonic() + 5.0
        while not sup.all_down() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert sup.all_down()
    finally:
        sup.stop_all(grace_s=2.0)


def test_no_restart_before_arm_nor_without_respawn_nor_while_stopping():
    out = io.StringIO()
    sup = Supervisor(out=out, policy=RestartPolicy(respawn=False, delay_s=0.05))
    try:
        child = sup.start(ChildSpec('quitter', [sys.executable, '-c', CHILD, '0.2', '3']))
        sup.wait_ready(10.0)
        sup.arm()
        _wait_for(out, r'quitter \(pid \d+\) exited with code 3; not restarted: respawn is off', 10.0)
        assert child.proc.poll() == 3
    finally:
        sup.stop_all(grace_s=2.0)
    out = io.StringIO()
    sup = Supervisor(out=out, policy=RestartPolicy(delay_s=0.05))
    child = sup.start(ChildSpec('sleeper', [sys.executable, '-c', CHILD, '60', '0']))
    sup.wait_ready(10.0)
    sup.arm()
    sup.stop_all(grace_s=2.0)
    time.sleep(0.3)
    assert 'restarted' not in out.getvalue() and child.proc.poll() is not None
