"""Issue 12's reproductions of hostile values, over DDS and HTTP against one launched simulated
fleet (2 robots, the warehouse map, its dashboard): each is now rejected at once with the field and
its range, and every node the launcher started is alive afterwards.

Before: FleetMove x = 1e308 killed the fleet planner with SIGSEGV (an OverflowError of
``floor(1e308 / 0.5 m)`` escaping the goal callback, which rclpy's EventsExecutor does not survive);
NavigateWaypoints x = 1e308 was accepted; the dashboard's POST of it took the fleet planner down;
``/fleet/dock`` with an unknown robot_b was accepted and aborted later; ``1e9`` in a send-goal goal
was the string '1e9'.
"""
from __future__ import annotations

import subprocess

import pytest
from omnifleet_interfaces.action import Dock, FleetMove, NavigateWaypoints
from omnifleet_interfaces.msg import Waypoint

from omnifleet_ros.testing import omnifleet_command, ros_env, unique_domain_id
from goal_probe import (ROBOTS, GoalProbe, dead_nodes, free_port, launch_fleet, post,
                        wait_for_dashboard)

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope='module')
def fleet():
    domain, port = unique_domain_id(), free_port()
    launcher, pids = launch_fleet(domain, port)
    probe = GoalProbe(domain)
    try:
        probe.wait_ready()
        wait_for_dashboard(port, ROBOTS)
        yield probe, launcher, pids, domain, port
    finally:
        probe.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(80))


def assert_all_alive(launcher, pids) -> None:
    assert not dead_nodes(launcher, pids), dead_nodes(launcher, pids)


def test_fleet_move_to_1e308_is_rejected_and_the_planner_lives(fleet):
    probe, launcher, pids, _, _ = fleet
    goal = FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=1.0e308, y=0.25, theta=0.0)])
    answer = probe.answer('/fleet/move', goal)
    assert not answer.accepted
    assert answer.reason == 'goals[0]: (1e+308, 0.25) m is outside the map (12.5 x 6.5 m)'
    goal = FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=0.25, y=0.25, theta=1e308)])
    assert probe.answer('/fleet/move', goal).reason.startswith(
        'goals[0].theta: 1e+308 rad is outside two turns either way')
    assert_all_alive(launcher, pids)
    # Still serving: a goal is answered (its own cell: accepted, then canceled at once).
    assert probe.answer('/fleet/move', FleetMove.Goal(
        robots=['robot1'], goals=[Waypoint(x=0.25, y=0.25, theta=0.0)])).accepted


def test_navigate_to_1e308_is_rejected_at_the_goal_callback(fleet):
    probe, launcher, pids, _, _ = fleet
    goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=1.0e308, y=0.25, theta=0.0)])
    answer = probe.answer('/robot1/navigate_waypoints', goal)
    assert not answer.accepted
    assert answer.reason == 'waypoints[0].x: 1e+308 m is outside the workspace (-1000..1000 m)'
    for fields, reason in [({'position_tolerance_m': 1e308}, 'position_tolerance_m: 1e+308 m'),
                           ({'earliest_arrival_s': [1e308]}, 'earliest_arrival_s[0]: 1e+308 s'),
                           ({'controller': 'x' * 5000}, "controller: unknown 'xxxx")]:
        goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=0.75, y=0.25)], **fields)
        answer = probe.answer('/robot2/navigate_waypoints', goal)
        assert not answer.accepted and answer.reason.startswith(reason) and len(answer.reason) < 200
    assert_all_alive(launcher, pids)


def test_dashboard_goal_to_1e308_is_http_400_with_the_reason(fleet):
    _, launcher, pids, _, port = fleet
    status, answer = post(port, '/api/goal', '{"robot":"robot2","x":1e308,"y":0.25}')
    assert status == 400 and answer['ok'] is False
    assert answer['message'] == 'goal: (1e+308, 0.25) m is outside the map (12.5 x 6.5 m)'
    status, answer = post(port, '/api/goal', '{"robot":"robot2","x":NaN,"y":0.25}')
    assert status == 400 and answer['message'] == 'goal.x: not a finite number (nan)'
    status, answer = post(port, '/api/goal', '[' * 2000 + ']' * 2000)
    assert status == 400 and answer['message'].startswith('body: not JSON')
    assert_all_alive(launcher, pids)


def test_dock_with_an_unknown_robot_is_rejected_at_once(fleet):
    probe, launcher, pids, _, _ = fleet
    answer = probe.answer('/fleet/dock', Dock.Goal(robot_a='robot1', robot_b='robot9', mode=0))
    assert not answer.accepted
    assert answer.reason == "robot_b: unknown robot 'robot9'; known: robot1, robot2"
    answer = probe.answer('/fleet/dock', Dock.Goal(robot_a='robot1', robot_b='r' * 500, mode=0))
    assert not answer.accepted and answer.reason.startswith('robot_b: 500 characters is longer')
    assert_all_alive(launcher, pids)


def test_send_goal_reads_1e9_as_a_number(fleet):
    _, launcher, pids, domain, _ = fleet
    run = subprocess.run(omnifleet_command(
        'send-goal', '/robot1/navigate_waypoints', 'omnifleet_interfaces/action/NavigateWaypoints',
        '{waypoints: [{x: 1e9, y: 0.25, theta: 0.0}]}'), env=ros_env(domain), capture_output=True,
        text=True, timeout=60)
    assert run.returncode == 1, run.stdout + run.stderr
    assert 'x: 1000000000.0' in run.stdout          # sent as a number, not as the text '1e9'
    assert ('Goal was rejected: waypoints[0].x: 1e+09 m is outside the workspace (-1000..1000 m)'
            in run.stdout)
    assert_all_alive(launcher, pids)
