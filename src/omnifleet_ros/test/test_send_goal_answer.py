"""send-goal against a server that never answers the goal request (its goal callback blocks, as a
server restarted a moment ago that lost the request looks to the client): it gives up after
--answer-timeout with the reason and exit code 3, instead of waiting for ever; a bad timeout is
refused by name. Real processes over DDS."""
from __future__ import annotations

import sys
import time

import pytest

from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(120)

SILENT_SERVER = '''
import threading, time
import rclpy
from rclpy.action import ActionServer
from omnifleet_interfaces.action import NavigateWaypoints
rclpy.init()
node = rclpy.create_node('silent_server')
def never_answer(_goal):
    print('goal request received', flush=True)
    threading.Event().wait()          # the request is never answered
server = ActionServer(node, NavigateWaypoints, '/robot1/navigate_waypoints', lambda gh: None,
                      goal_callback=never_answer)
print('silent server: ready', flush=True)
rclpy.spin(node)
'''
GOAL = '{waypoints: [{x: 0.25, y: 0.25, theta: 0.0}]}'
TYPE = 'omnifleet_interfaces/action/NavigateWaypoints'


def test_a_goal_request_never_answered_ends_send_goal_with_exit_3_and_the_reason():
    env = ros_env(unique_domain_id())
    with Process([sys.executable, '-c', SILENT_SERVER], env, 'silent_server') as server:
        server.wait_for_line('silent server: ready', 30)
        start = time.monotonic()
        with Process(omnifleet_command('send-goal', '/robot1/navigate_waypoints', TYPE, GOAL,
                                       '--server-timeout', '30', '--answer-timeout', '2'),
                     env, 'send-goal') as sender:
            code = sender.wait(60)
        took = time.monotonic() - start
        server.wait_for_line('goal request received', 5)       # it was sent, and taken
        assert code == 3, sender.output
        assert 'No answer to the goal from /robot1/navigate_waypoints within 2 s' in sender.output
        print(f'send-goal gave up {took:.1f} s after it started (answer timeout 2 s)')


@pytest.mark.parametrize('value', ['0', '-1', 'nan', 'inf'])
def test_a_bad_answer_timeout_is_refused_by_name(value):
    with Process(omnifleet_command('send-goal', '/robot1/navigate_waypoints', TYPE, GOAL,
                                   '--answer-timeout', value), ros_env(unique_domain_id()),
                 'send-goal') as out:
        assert out.wait(60) == 2
        assert '--answer-timeout: must be a finite number > 0 s' in out.output
