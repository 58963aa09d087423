"""No stuck state, over real DDS (2 simulated robots, ideal plant, odometry poses; one launched
fleet for the module): a bridge paused for 3 s (SIGSTOP) holds the fleet, which resumes; a
send-goal client ended by SIGTERM cancels its goal; one whose server dies mid-goal exits non-zero
with the reason; a direct navigate goal that preempts the fleet's does not leave the FleetMove
running for ever nor block the next one. Judged on ground truth (/robotN/ground_truth)."""
from __future__ import annotations

import math
import os
import signal
import time

import pytest
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import FleetMove, NavigateWaypoints
from omnifleet_interfaces.msg import Waypoint

from fleet_client import FleetClient
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id
from supervision_helpers import (COLLISION_M, assert_at_goals, cell, current_pid, send_until_accepted,
                                 wait_moving, wait_restarted, wait_still, launched_two_robots)

pytestmark = pytest.mark.timeout(240)
NAMES = ['robot1', 'robot2']
Result = FleetMove.Result


@pytest.fixture(scope='module')
def fleet():
    def add_navigate_clients(client):
        client.nav = {n: client.action_client(NavigateWaypoints, f'/{n}/navigate_waypoints')
                      for n in NAMES}
    domain = unique_domain_id()
    with launched_two_robots(domain, 150, add_navigate_clients) as (client, launcher):
        yield client, launcher, domain


def _shuttle(client: FleetClient):
    """A FleetMove two cells along the top aisle, away from home or back."""
    r1 = client.truth['robot1']
    home = [cell(0, 0), cell(1, 0)]
    away = [cell(2, 0), cell(3, 0)]
    return client.goal(NAMES, away if math.hypot(r1.x - 0.25, r1.y - 0.25) < 0.25 else home)


def _home(client: FleetClient) -> None:
    """Both robots back at their start cells (robot1 then has the first cross aisle below it)."""
    wait_still(client)
    r1 = client.truth['robot1']
    if math.hypot(r1.x - 0.25, r1.y - 0.25) > 0.03:
        back = client.goal(NAMES, [cell(0, 0), cell(1, 0)])
        assert_at_goals(client, client.result(send_until_accepted(client, back), 90), back)


def test_a_paused_bridge_holds_the_fleet_and_it_resumes(fleet):
    client, launcher, _ = fleet
    client.reset_gap()
    goal = _shuttle(client)
    start = dict(client.truth)
    handle = send_until_accepted(client, goal)
    wait_moving(client, start)
    bridge = current_pid(launcher, 'mock_bridge[robot1-robot2]')
    os.kill(bridge, signal.SIGSTOP)
    try:
        client.spin_for(3.0)
    finally:
        os.kill(bridge, signal.SIGCONT)
    response = client.result(handle, 90)
    assert 'rejected by the navigate server' not in response.result.error_msg
    assert_at_goals(client, response, goal)
    states = {p.state for _, fb in client.feedback for p in fb.robots}
    assert 'unresponsive' in states, 'the pause was not noticed'
    assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)


def _send_goal(domain: int, robot: str, x: float, y: float) -> Process:
    return Process(omnifleet_command(
        'send-goal', f'/{robot}/navigate_waypoints', 'omnifleet_interfaces/action/NavigateWaypoints',
        f'{{waypoints: [{{x: {x}, y: {y}, theta: 0.0}}], max_speed_mps: 0.2}}'),
        ros_env(domain), 'send-goal')


def test_send_goal_ended_by_sigterm_cancels_its_goal_and_the_robot_stops(fleet):
    client, _, domain = fleet
    _home(client)
    start = dict(client.truth)
    target = (0.25, 3.25)                                 # down the first cross aisle
    with _send_goal(domain, 'robot1', *target) as sender:
        sender.wait_for_line(r'Goal accepted with ID', 30)
        wait_moving(client, start)
        os.kill(sender.pid, signal.SIGTERM)
        code = sender.wait(20)
        assert code == 128 + signal.SIGTERM, sender.output
        assert 'SIGTERM: canceling the goal' in sender.output
        assert 'Goal finished with status: CANCELED' in sender.output, sender.output
    stopped = wait_still(client, timeout_s=10)['robot1']
    assert target[1] - stopped.y > 1.5, stopped            # it stopped, far from the goal


def test_send_goal_whose_server_dies_exits_non_zero_with_the_reason(fleet):
    client, launcher, domain = fleet
    _home(client)
    start = dict(client.truth)
    with _send_goal(domain, 'robot1', 0.25, 3.25) as sender:
        sender.wait_for_line(r'Goal accepted with ID', 30)
        wait_moving(client, start)
        since = len(launcher.lines)
        os.kill(current_pid(launcher, 'navigate_server[robot1-robot2]'), signal.SIGKILL)
        killed = time.monotonic()
        code = sender.wait(40)
        took = time.monotonic() - killed
        assert code == 3, sender.output
        assert 'lost the goal' in sender.output and 'the result is unknown' in sender.output
    wait_restarted(client, launcher, 'navigate_server[robot1-robot2]', since)
    wait_still(client, timeout_s=10)
    print(f'send-goal gave up {took:.1f} s after its server was killed: '
          f'{sender.output.splitlines()[-1]}')


def test_a_direct_goal_preempting_the_fleets_does_not_leave_the_fleet_move_stuck(fleet):
    client, _, _ = fleet
    _home(client)
    client.reset_gap()
    # robot2 alone, two cells along the aisle: the fleet sends it one goal (nobody to wait for).
    goal = client.goal(['robot2'], [cell(3, 0)])
    start = client.truth['robot2']
    handle = send_until_accepted(client, goal)
    client.spin_while_not(lambda: client.truth['robot2'].x - start.x > 0.1, 30, 'robot2 still')
    here = client.truth['robot2']
    direct = NavigateWaypoints.Goal(waypoints=[Waypoint(x=here.x, y=here.y, theta=0.0)],
                                    max_speed_mps=0.1)
    direct_handle = client.spin_until(client.nav['robot2'].send_goal_async(direct), 20)
    response = client.result(handle, 60)           # never runs for ever
    r = response.result
    if direct_handle.accepted:
        # The fleet's goal was preempted: the FleetMove fails with the reason.
        client.spin_until(direct_handle.get_result_async(), 30)
        assert response.status == GoalStatus.STATUS_ABORTED, r
        assert r.error_code == Result.ROBOT_FAILED, r.error_msg
        assert 'robot2 failed: its navigate goal was preempted by another client' in r.error_msg
    else:
        # The navigate server refused a second commander: the fleet went on.
        assert response.status == GoalStatus.STATUS_SUCCEEDED, r.error_msg
    assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
    wait_still(client)
    # The next FleetMove is taken, not refused because of the old one.
    again = client.goal(NAMES, [cell(0, 0), cell(1, 0)])
    handle = client.send(again)
    assert handle.accepted, client.rejection_reason(again)
    assert_at_goals(client, client.result(handle, 90), again)
