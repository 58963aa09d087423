"""Ctrl-C on a launched fleet ends every node cleanly, over real DDS.

`omnifleet launch --sim --robots 4 --group-size 1` (a bridge, a localization and a navigate server per
robot, the fleet planner, the task dispatcher, the dock coordinator), SIGINT to the launcher by pid:
every child exits with code 0 within the launcher's grace period, and no node prints a traceback
(a signal that shut rclpy down under a running callback made its publish fail with one).
"""
from __future__ import annotations

import re
import signal

import pytest

from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id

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
