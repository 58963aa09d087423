"""Ctrl-C on a launched fleet ends every node cleanly, over real DDS; and the launcher's stop is
bounded when nodes do not end.

`omnifleet launch --sim --robots 4 --group-size 1` (a bridge, a localization and a navigate server per
robot, the fleet planner, the task dispatcher, the dock coordinator), SIGINT to the launcher by pid:
every child exits with code 0 within the launcher's grace period, and no node prints a traceback
(a signal that shut rclpy down under a running callback made its publish fail with one).

A launcher stopped in its start-up (a stalled simulator keeps it from ready) with nodes that cannot
end (SIGSTOP: a node stalled by load, or one that ignores SIGINT): it stops at once, kills each of
them after its grace (a second signal cuts the recorder's), names each and what its kill lost, exits
3 (not clean) and leaves no process.
"""
from __future__ import annotations

import os
import re
import signal
import sys
import time

import pytest

from omnifleet_ros.testing import (Process, is_running, omnifleet_command, ros_env,
                                   unique_domain_id)

pytestmark = pytest.mark.timeout(240)
BAD = re.compile(r'Traceback|FATAL|context is invalid|Error occurred at')


def test_sigint_ends_every_node_with_code_0_and_no_traceback():
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '4', '--group-size', '1',
                                         '--noise', 'ideal'), ros_env(unique_domain_id()), 'launch')
    try:
        launcher.wait_for_line(r'\[launch\] ready: 4 simulated robot', 150)
        started = set(re.findall(r'started (\S+) pid \d+', launcher.output))
        assert len(started) >= 12, started
        launcher.proc.send_signal(signal.SIGINT)
        assert launcher.wait(30) == 0, launcher.output_tail(80)
        out = launcher.output
        exited = dict(re.findall(r'\[launch\] (\S+) \(pid \d+\) exited with code (-?\d+)', out))
        assert set(exited) == started, (sorted(started), exited)
        assert all(code == '0' for code in exited.values()), exited
        bad = [line for line in launcher.lines if BAD.search(line)]
        assert not bad, '\n'.join(bad[:20])
    finally:
        launcher.stop(timeout_s=10)


def test_a_launcher_stopped_in_its_start_up_kills_stalled_nodes_within_the_bound(tmp_path):
    bag = tmp_path / 'bag'
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '1', '--localization', 'odom',
                                         '--no-fleet', '--no-docking', '--record', str(bag),
                                         '--stop-grace', '1'), ros_env(unique_domain_id()), 'launch')
    try:
        bridge = int(launcher.wait_for_line(r'started mock_bridge\[robot1\] pid (\d+)', 60).group(1))
        os.kill(bridge, signal.SIGSTOP)        # no odometry: the launcher cannot get ready
        recorder = int(launcher.wait_for_line(r'started recorder pid (\d+)', 60).group(1))
        launcher.wait_for_line(r'\[recorder\] recorder: ready', 60)      # its bag is open
        os.kill(recorder, signal.SIGSTOP)
        pids = [int(pid) for pid in re.findall(r'started \S+ pid (\d+)', launcher.output)]
        start = time.monotonic()
        launcher.proc.send_signal(signal.SIGINT)
        # --stop-grace 1, then SIGTERM, then SIGKILL 2 s later
        launcher.wait_for_line(rf'mock_bridge\[robot1\] \(pid {bridge}\) did not stop within '
                               r'3\.\d s; killed', 10)
        launcher.proc.send_signal(signal.SIGTERM)          # the recorder's 20 s grace ends
        code = launcher.wait(10)
        took = time.monotonic() - start
        left = launcher.descendants()
    finally:
        launcher.stop(timeout_s=5)
    out = launcher.output
    assert code == 3, launcher.output_tail(40)
    assert took < 8.0, (took, launcher.output_tail(40))       # 1 + 2 s, then 2 s after the SIGTERM
    assert left == [] and all(not os.path.exists(f'/proc/{pid}') for pid in pids), (left, pids)
    assert '[launch] stopping during the start-up (SIGINT' in out
    # The navigate server, not stalled, ends on the SIGINT, or (a loaded machine: more than the 1 s
    # grace) on the SIGTERM after it; a node still importing its modules dies of the SIGINT.
    assert re.search(r'navigate_server\[robot1\] \(pid \d+\) (exited with code 0|killed by '
                     r'SIG(INT|TERM))', out), out
    assert f'recorder (pid {recorder}): SIGTERM (a second signal to the launcher)' in out
    assert re.search(rf'recorder \(pid {recorder}\) did not stop within \d\.\d s; killed: the bag '
                     rf'{re.escape(str(bag))} is not closed', out), out
    assert re.search(r'stopped, not clean: .*mock_bridge\[robot1\] killed after 3\.\d s.*recorder '
                     r'killed after .*has no metadata\.yaml', out), out
    assert 'restart' not in out


STARTER = ('import subprocess, sys, time\n'
           'child = subprocess.Popen(sys.argv[1:], start_new_session=True)\n'
           'print(f"launcher pid {child.pid}", flush=True)\n'
           'time.sleep(600)\n')


def test_a_launcher_whose_starter_is_killed_stops_its_nodes():
    # A test's or a benchmark's process (here a starter in between, so that it can be SIGKILLed
    # without the launcher's own process group) dies without stopping its launcher.
    starter = Process([sys.executable, '-c', STARTER,
                       *omnifleet_command('launch', '--sim', '--robots', '1', '--localization',
                                          'odom', '--no-fleet', '--no-docking', '--noise', 'ideal')],
                      ros_env(unique_domain_id()), 'starter')
    pids = []
    try:
        launcher = int(starter.wait_for_line(r'launcher pid (\d+)', 30).group(1))
        pids = [launcher]
        starter.wait_for_line(r'\[launch\] ready: 1 simulated robot', 120)
        pids += [int(pid) for pid in re.findall(r'started \S+ pid (\d+)', starter.output)]
        assert len(pids) >= 3, starter.output_tail(40)
        os.kill(starter.pid, signal.SIGKILL)
        deadline = time.monotonic() + 30
        while any(is_running(pid) for pid in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(is_running(pid) for pid in pids), (
            [pid for pid in pids if is_running(pid)], starter.output_tail(40))
        starter.wait_for_line(r'\[launch\] the process that started this launcher .* is gone', 5)
        starter.wait_for_line(r'\[launch\] stopped: every node ended on SIGINT with code 0', 5)
    finally:
        for pid in pids:
            if is_running(pid):
                os.killpg(pid, signal.SIGKILL)
        starter.stop(timeout_s=5)
