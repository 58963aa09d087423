"""The launcher's supervision without ROS: the restart policy (delays, back-off, limit) as a pure
function of times, the Supervisor restarting real (non-ROS) child processes, and its bounded stop
(a child that ignores SIGINT and SIGTERM is killed after its grace, named in the log)."""
from __future__ import annotations

import io
import os
import re
import signal
import sys
import time

import pytest

from omnifleet_ros.supervisor import (ChildSpec, RestartPolicy, RestartTracker, StopRequested,
                                      Supervisor, describe_exit)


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


POLITE = ("import signal, sys, time; signal.signal(signal.SIGINT, lambda *_: sys.exit(0)); "
          "print('child: ready', flush=True); time.sleep(60)")
STUBBORN = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "signal.signal(signal.SIGTERM, signal.SIG_IGN); print('child: ready', flush=True); "
            "time.sleep(60)")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_child_that_ignores_sigint_and_sigterm_is_killed_after_its_grace_and_named():
    out = io.StringIO()
    sup = Supervisor(out=out)
    polite = sup.start(ChildSpec('polite', [sys.executable, '-c', POLITE]))
    stubborn = sup.start(ChildSpec('stubborn', [sys.executable, '-c', STUBBORN],
                                   lost_if_killed='its file is not closed'))
    sup.wait_ready(10.0)
    sup.arm()
    start = time.monotonic()
    problems = sup.stop_all(grace_s=0.3, kill_after_s=0.3)
    took = time.monotonic() - start
    log = out.getvalue()
    assert took < 2.0, (took, log)            # grace + kill_after + the exit lines
    assert _gone(polite.pid) and _gone(stubborn.pid)
    assert polite.proc.returncode == 0 and stubborn.proc.returncode == -signal.SIGKILL
    assert f'stubborn (pid {stubborn.pid}): SIGTERM (it did not stop within 0.3 s)' in log
    assert re.search(rf'stubborn \(pid {stubborn.pid}\) did not stop within 0\.\d s; killed: its '
                     r'file is not closed', log), log
    assert f'polite (pid {polite.pid}) exited with code 0' in log      # its exit line is out
    assert len(problems) == 1 and problems[0].startswith('stubborn killed after 0.'), problems
    assert 'restart' not in log


def test_a_second_signal_ends_the_grace_at_once_and_a_clean_stop_has_no_problems():
    out = io.StringIO()
    sup = Supervisor(out=out)
    stubborn = sup.start(ChildSpec('stubborn', [sys.executable, '-c', STUBBORN], stop_grace_s=60.0))
    sup.wait_ready(10.0)
    start = time.monotonic()
    problems = sup.stop_all(grace_s=60.0, kill_after_s=0.3,
                            hurried=lambda: time.monotonic() - start > 0.3)
    assert time.monotonic() - start < 2.0, out.getvalue()
    assert f'stubborn (pid {stubborn.pid}): SIGTERM (a second signal to the launcher)' in out.getvalue()
    assert len(problems) == 1 and re.fullmatch(r'stubborn killed after 0\.\d s', problems[0]), problems
    sup = Supervisor(out=io.StringIO())
    sup.start(ChildSpec('polite', [sys.executable, '-c', POLITE]))
    sup.wait_ready(10.0)
    assert sup.stop_all(grace_s=5.0) == []


def test_wait_ready_gives_up_once_a_stop_is_asked_for():
    sup = Supervisor(out=io.StringIO())
    sup.start(ChildSpec('mute', [sys.executable, '-c', 'import time; time.sleep(60)']))
    start = time.monotonic()
    try:
        with pytest.raises(StopRequested, match='mute'):
            sup.wait_ready(60.0, stopped=lambda: time.monotonic() - start > 0.2)
        assert time.monotonic() - start < 2.0
    finally:
        sup.stop_all(grace_s=2.0)
