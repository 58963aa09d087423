"""Goals at any time over real DDS (issue 13, item 1): a FleetMove for idle robots is accepted and
done while another robot is mid-path, and a FleetMove naming a moving robot preempts its part of
the earlier goal while the earlier goal's other robot carries on. Judged on the simulator's ground
truth (/robotN/ground_truth): every robot ends at its goal, no two centres ever closer than two
footprint radii (and the collision plugin fails the test on any simulator collision line)."""
from __future__ import annotations

import math

import pytest
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import FleetMove

from omnifleet_ros.testing import unique_domain_id
from fleet_client import FOOTPRINT_RADIUS_M, FleetClient
from test_fleet_ros import MOVE_ONLY, assert_arrived, cell, launch_fleet

Result = FleetMove.Result
COLLISION_M = 2 * FOOTPRINT_RADIUS_M
pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope='module')
def fleet():
    domain = unique_domain_id()
    # robot1, robot2, robot3 at cells (0, 0), (1, 0), (2, 0) of the default warehouse; ideal plant.
    launcher, _pids = launch_fleet(domain, '--robots', '3', '--noise', 'ideal', '--localization', 'odom',
                                   *MOVE_ONLY)
    client = FleetClient(domain, ['robot1', 'robot2', 'robot3'])
    try:
        client.wait_ready()
        yield client
    finally:
        client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(80))


def truth_at(client: FleetClient, name: str, goal_cell) -> bool:
    p = client.truth[name]
    return math.hypot(p.x - goal_cell[0], p.y - goal_cell[1]) < 0.03


def test_a_goal_for_an_idle_robot_runs_while_another_is_mid_path(fleet):
    client = fleet
    client.reset_gap()
    first = client.goal(['robot1'], [cell(0, 4, math.pi / 2)])      # 2 m down the aisle x = 0.25
    h1 = client.send(first)
    assert h1.accepted, client.rejection_reason(first)
    r1 = h1.get_result_async()
    start_y = client.truth['robot1'].y
    # Mid-path: robot1 has crossed at least one cell (on ground truth) and is not done.
    client.spin_while_not(lambda: client.truth['robot1'].y - start_y > 0.5, 30,
                          lambda: f'robot1 did not move off its cell: {client.truth["robot1"]}')
    assert not r1.done()
    # robot2, idle beside it, follows it into the same aisle: planned around robot1's remaining
    # path (it enters each cell only after robot1 has left it), robot1 is not stopped.
    second = client.goal(['robot2'], [cell(0, 2, math.pi / 2)])
    h2 = client.send(second)
    assert h2.accepted, client.rejection_reason(second)
    assert not r1.done() and not truth_at(client, 'robot1', cell(0, 4))
    resp2 = client.result(h2, 60)
    resp1 = client.spin_until(r1, 60, 'first result')
    assert_arrived(client, resp1, first)
    assert_arrived(client, resp2, second)
    assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
    assert client.min_gap_between('robot1', 'robot2') > COLLISION_M


def test_a_goal_naming_a_moving_robot_preempts_its_part_and_the_others_carry_on(fleet):
    client = fleet
    client.reset_gap()
    client.feedback.clear()
    # robot1 (at (0, 4)) goes on down the aisle; robot3 (at (2, 0)) goes right along the top aisle.
    earlier = client.goal(['robot1', 'robot3'], [cell(0, 6), cell(10, 0)])
    h1 = client.send(earlier)
    assert h1.accepted, client.rejection_reason(earlier)
    r1 = h1.get_result_async()
    start_x = client.truth['robot3'].x
    client.spin_while_not(lambda: client.truth['robot3'].x - start_x > 0.4, 30,
                          lambda: f'robot3 did not move: {client.truth["robot3"]}')
    newer = client.goal(['robot3'], [cell(5, 2, -math.pi / 2)])     # down the cross aisle x = 2.75
    h2 = client.send(newer)
    assert h2.accepted, client.rejection_reason(newer)
    resp2 = client.result(h2, 60)
    assert_arrived(client, resp2, newer)
    resp1 = client.spin_until(r1, 60, 'earlier result')
    assert resp1.status == GoalStatus.STATUS_ABORTED
    result = resp1.result
    assert result.error_code == Result.CANCELED
    outcomes = {o.name: o for o in result.outcomes}
    assert outcomes['robot1'].error_code == Result.NONE, outcomes['robot1'].error_msg
    assert outcomes['robot3'].error_code == Result.CANCELED
    assert 'robot3 preempted by a newer fleet goal' in outcomes['robot3'].error_msg
    assert 'robot3 preempted by a newer fleet goal' in result.error_msg
    assert truth_at(client, 'robot1', cell(0, 6))          # the earlier goal's other robot arrived
    assert truth_at(client, 'robot3', cell(5, 2))
    assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
