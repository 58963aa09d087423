"""The navigate_waypoints action server over real DDS, between real processes (simulated robot)."""
from __future__ import annotations

import math
import os
import re
import signal
import statistics
import subprocess
import time

import pytest
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import NavigateWaypoints

from omnifleet_core.tracking import drive_compensation_options
from omnifleet_ros.params import drive_arguments
from omnifleet_ros.testing import Process, node_command, omnifleet_command, ros_env, unique_domain_id
from ros_client import RobotClient

Result = NavigateWaypoints.Result
pytestmark = pytest.mark.timeout(180)


def start_robot(domain: int, noise: str = 'ideal'):
    env = ros_env(domain)
    bridge = Process(node_command('mock_bridge', '-r', '__ns:=/robot1',
                                  '-p', f'noise_profile:={noise}',
                                  '-p', 'initial_poses:=[0.25, 0.25, 0.0]'), env, 'mock_bridge')
    server = Process(node_command('navigate_server', '-r', '__ns:=/robot1',    # the plant's drive
                                  *drive_arguments(drive_compensation_options(noise), 'drive_')),
                     env, 'navigate_server')
    bridge.wait_for_line(r': ready', 60)
    server.wait_for_line(r': ready', 60)
    return bridge, server


@pytest.fixture(scope='module')
def robot():
    domain = unique_domain_id()
    bridge, server = start_robot(domain)
    client = RobotClient(domain)
    try:
        client.wait_ready()
        yield client, domain, server
    finally:
        client.close()
        server.stop()
        bridge.stop()
        print('navigate_server output:\n' + server.output_tail(80))


def test_goal_succeeds_with_figures(robot):
    client, _, server = robot
    handle = client.send(client.goal([(0.75, 0.25, 0.0), (0.75, 0.75, 0.5)]))
    assert handle.accepted
    response = client.result(handle, 60)
    r = response.result
    assert response.status == GoalStatus.STATUS_SUCCEEDED, r.error_msg
    assert r.error_code == Result.NONE
    assert math.hypot(r.final_pose.x - 0.75, r.final_pose.y - 0.75) < 0.011
    assert abs(r.final_pose.theta - 0.5) < 0.021
    assert 0 < r.max_deviation_m < 0.02 and 0 < r.rmse_m <= r.max_deviation_m
    assert 3.0 < r.duration_s < 30.0
    fb = client.feedback[-1]
    assert fb.current_waypoint_index == 1 and fb.distance_remaining_m < 0.1
    # The simulator's ground truth agrees (ideal profile).
    truth = client.fresh_truth()
    assert math.hypot(truth.x - 0.75, truth.y - 0.75) < 0.015
    # Every type support lookup of the server's topics and action succeeded: one that fails (say the
    # introspection type support rmw_fastrtps_cpp describes a type with) leaves its error set, and
    # the next error of the process prints rcutils' "error state is being overwritten" block.
    assert 'rcutils_set_error_state' not in server.output, server.output_tail(40)


def test_feedback_at_10_hz(robot):
    """Feedback at feedback_rate_hz (10 Hz), not at the control rate (20 Hz): the median interval
    between arrivals (robust to a delivery delayed by a busy machine)."""
    client, _, _ = robot
    client.feedback.clear()
    client.feedback_times.clear()
    response = client.result(client.send(client.goal([(1.25, 0.75, 0.0)])), 60)
    assert response.status == GoalStatus.STATUS_SUCCEEDED
    times = client.feedback_times
    assert len(times) >= 20, f'{len(times)} feedback messages'
    interval = statistics.median(b - a for a, b in zip(times, times[1:]))
    assert 0.09 <= interval <= 0.11, f'median feedback interval {interval:.3f} s'


def test_cancel_stops_the_robot(robot):
    client, _, _ = robot
    handle = client.send(client.goal([(3.0, 0.75, 0.0)]))
    client.spin_for(1.5)
    assert client.speed_since(time.monotonic() - 0.5) > 0.1      # it is moving
    client.spin_until(handle.cancel_goal_async(), 10)
    response = client.result(handle, 10)
    assert response.status == GoalStatus.STATUS_CANCELED
    assert response.result.error_code == Result.CANCELED
    client.spin_for(0.5)
    t0 = time.monotonic()
    client.spin_for(1.0)
    assert client.speed_since(t0) < 0.005


def test_new_goal_preempts_the_running_one(robot):
    client, _, _ = robot
    first = client.send(client.goal([(0.25, 0.75, 0.0)]))
    client.spin_for(1.0)
    second = client.send(client.goal([(0.5, 0.5, 0.0)]))
    assert first.accepted and second.accepted
    r1 = client.result(first, 10)
    assert r1.status == GoalStatus.STATUS_ABORTED
    assert r1.result.error_code == Result.PREEMPTED
    r2 = client.result(second, 60)
    assert r2.status == GoalStatus.STATUS_SUCCEEDED
    assert math.hypot(r2.result.final_pose.x - 0.5, r2.result.final_pose.y - 0.5) < 0.011


def test_a_robot_that_cannot_move_times_out_stopped_and_says_how_far_it_was(robot):
    client, _, _ = robot
    client.set_speed_scales('robot1/mock_bridge', [0.0])      # the wheels no longer turn
    try:
        start = client.truth[-1][1]
        goal = client.goal([(start.x + 0.1, start.y, start.theta)])   # no turn, whatever went before
        handle = client.send(goal)
        assert handle.accepted
        # The limit: 3 x 0.1 m at 0.2 m/s, plus 20 s.
        response = client.result(handle, 40)
        r = response.result
        assert response.status == GoalStatus.STATUS_ABORTED
        assert r.error_code == Result.TIMEOUT
        assert re.search(r'not arrived after 2[12] s \(100\.0 mm and 0\.0 deg from the last waypoint\)',
                         r.error_msg), r.error_msg
        assert 21.0 < r.duration_s < 25.0
        assert client.last_cmd_vel_is_zero()
    finally:
        client.set_speed_scales('robot1/mock_bridge', [1.0])


@pytest.mark.parametrize('points, fields, reason', [
    ([], {}, 'waypoints: empty'),
    ([(float('nan'), 0.0, 0.0)], {}, r'waypoints[0].x: not a finite number'),
    ([(0.0, 0.0, 0.0), (0.0, float('inf'), 0.0)], {}, r'waypoints[1].y: not a finite number'),
    ([(1.0, 0.0, 0.0)], {'position_tolerance_m': 0.0},
     'position_tolerance_m: 0 m is outside the range (> 0 and <= 1 m)'),
    ([(1.0, 0.0, 0.0)], {'heading_tolerance_rad': -0.1}, 'heading_tolerance_rad: -0.1 rad is outside'),
    ([(1.0e308, 0.25, 0.0)], {}, 'waypoints[0].x: 1e+308 m is outside the workspace (-1000..1000 m)'),
    ([(1.0, 0.0, 0.0)], {'max_speed_mps': 0.5}, 'max_speed_mps: 0.500 m/s is above'),
    ([(0.1 * i, 0.0, 0.0) for i in range(NavigateWaypoints.Goal.MAX_WAYPOINTS + 1)], {},
     'is more than the limit'),
    ([(1.0, 0.0, 0.0)], {'controller': 'fuzzy'}, "controller: unknown 'fuzzy'"),
    ([(1.0, 0.0, 0.0)], {'earliest_arrival_s': [1.0, 2.0]}, 'earliest_arrival_s: need one per'),
])
def test_bad_goals_are_rejected_with_a_reason(robot, points, fields, reason):
    client, _, _ = robot
    goal = client.goal(points, **fields)
    handle = client.send(goal)
    assert not handle.accepted
    assert reason in client.rejection_reason(goal)


def test_send_goal_cli_prints_the_reason_and_the_result(robot):
    _, domain, _ = robot
    env = ros_env(domain)
    action = ['/robot1/navigate_waypoints', 'omnifleet_interfaces/action/NavigateWaypoints']
    bad = subprocess.run(omnifleet_command('send-goal', *action, '{waypoints: []}'), env=env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1
    assert 'Goal was rejected: waypoints: empty' in bad.stdout
    typo = subprocess.run(omnifleet_command('send-goal', *action, '{waypoints: [{x: 1, yy: 2}]}'),
                          env=env, capture_output=True, text=True, timeout=60)
    assert typo.returncode == 2
    assert 'waypoints[0].yy: unknown field' in typo.stderr
    trunc = subprocess.run(omnifleet_command('send-goal', '/robot1/navigate_waypoints',
                                             'omnifleet_interfaces/action/Dock',
                                             '{robot_a: a, robot_b: b, mode: 1.5}'),
                           env=env, capture_output=True, text=True, timeout=60)
    assert trunc.returncode == 2 and 'mode: expected an integer' in trunc.stderr
    good = subprocess.run(omnifleet_command('send-goal', *action,
                                            '{waypoints: [{x: 0.25, y: 0.25, theta: 0.0}]}',
                                            '--feedback'),
                          env=env, capture_output=True, text=True, timeout=90)
    assert good.returncode == 0, good.stdout + good.stderr
    assert 'Goal finished with status: SUCCEEDED' in good.stdout
    assert 'error_code: 0' in good.stdout and 'max_deviation_m:' in good.stdout


def test_stale_pose_stops_the_robot_and_aborts():
    domain = unique_domain_id()
    bridge, server = start_robot(domain)
    client = RobotClient(domain)
    try:
        client.wait_ready()
        handle = client.send(client.goal([(3.0, 0.25, 0.0)]))
        client.spin_for(1.0)
        os.kill(bridge.pid, signal.SIGSTOP)          # odometry stops arriving
        try:
            response = client.result(handle, 5)
        finally:
            os.kill(bridge.pid, signal.SIGCONT)
        assert response.status == GoalStatus.STATUS_ABORTED
        assert response.result.error_code == Result.POSE_STALE
        assert 'no pose for' in response.result.error_msg
        client.spin_for(1.0)                         # the bridge resumes: zero command / timeout
        t0 = time.monotonic()
        client.spin_for(1.0)
        assert client.speed_since(t0) < 0.005
    finally:
        client.close()
        server.stop()
        bridge.stop()


def test_launcher_prints_ready_and_ends_its_children():
    domain = unique_domain_id()
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '2'), ros_env(domain),
                       'launch')
    try:
        launcher.wait_for_line(r'\[launch\] ready: 2 simulated robot', 90)
        pids = [int(m) for m in __import__('re').findall(r'started \S+ pid (\d+)', launcher.output)]
        # mock_bridge, localization, navigate_server (both robots); fleet_planner, task_dispatcher,
        # dock_coordinator
        assert len(pids) == 6, launcher.output_tail(20)
        os.kill(launcher.pid, signal.SIGTERM)
        assert launcher.wait(20) == 0
        for pid in pids:
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
    finally:
        launcher.stop()
