"""Supervision over real DDS: with 2 simulated robots on a FleetMove, each node kind is killed once
(SIGKILL) mid-mission. The launcher restarts it; the robots stop or hold (ground truth); no two come
closer than two footprint radii; the mission in progress ends (never stuck) unless its own server
was the one killed; and a new FleetMove afterwards takes every robot to its goal (ground truth
within 2 cm). One launched fleet for the module (ideal plant, fused localization)."""
from __future__ import annotations

import math
import os
import signal
import time

import pytest
from action_msgs.msg import GoalStatus

from fleet_client import FleetClient
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id
from supervision_helpers import (COLLISION_M, TruthSteps, assert_at_goals, cell, current_pid,
                                 send_until_accepted, wait_moving, wait_restarted, wait_still)

pytestmark = pytest.mark.timeout(300)
NAMES = ['robot1', 'robot2']
# The robots shuttle two cells along the top aisle and back, one behind the other.
HOME = [cell(0, 0), cell(1, 0)]
AWAY = [cell(2, 0), cell(3, 0)]
GROUP = 'robot1-robot2'


@pytest.fixture(scope='module')
def fleet():
    domain = unique_domain_id()
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '2', '--noise', 'ideal'),
                       ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 150)
        client = FleetClient(domain, NAMES)
        client.wait_ready()
        client.steps = TruthSteps(client)
        yield client, launcher
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(400))


def _targets(client: FleetClient):
    """The configuration the robots are not in (they start at HOME)."""
    r1 = client.truth['robot1']
    near_home = math.hypot(r1.x - HOME[0][0], r1.y - HOME[0][1]) < 0.25
    return AWAY if near_home else HOME


@pytest.mark.parametrize('node, mission_ends', [
    ('dock_coordinator', True),
    (f'navigate_server[{GROUP}]', True),
    (f'localization[{GROUP}]', True),
    (f'mock_bridge[{GROUP}]', True),
    ('fleet_planner', False),          # its FleetMove dies with it
])
def test_a_node_killed_mid_mission_is_restarted_and_the_fleet_goes_on(fleet, node, mission_ends):
    client, launcher = fleet
    client.reset_gap()
    start = dict(client.truth)
    goal = client.goal(NAMES, _targets(client))
    handle = send_until_accepted(client, goal)
    wait_moving(client, start)
    since = len(launcher.lines)
    pid = current_pid(launcher, node)
    os.kill(pid, signal.SIGKILL)
    killed = time.monotonic()
    new_pid = wait_restarted(client, launcher, node, since)
    restarted_s = time.monotonic() - killed
    assert new_pid != pid
    assert f'{node} (pid {pid}) killed by SIGKILL; restarting it' in launcher.output
    if mission_ends:
        # The mission in progress ends (arrived, or failed / unresponsive with the reason).
        response = client.result(handle, 90)
        r = response.result
        assert response.status in (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED), r
        if response.status == GoalStatus.STATUS_ABORTED:
            assert r.error_msg, 'aborted without a reason'
        outcome = r.error_msg or 'succeeded'
    else:
        outcome = 'lost with the planner'
    wait_still(client)
    # A new FleetMove from wherever they stand succeeds.
    again = client.goal(NAMES, _targets(client))
    handle = send_until_accepted(client, again)
    assert_at_goals(client, client.result(handle, 120), again)
    assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
    # The simulated world outlived a simulator restart: no robot jumped between two true poses.
    assert client.steps.max_step_m < 0.03, client.steps.where
    print(f'{node}: restarted (pid {new_pid}) and ready {restarted_s:.1f} s after the kill; the '
          f'mission in progress: {outcome}; closest approach {client.min_gap_m:.3f} m')
