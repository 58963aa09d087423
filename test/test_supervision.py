"""Supervision over real DDS: with 2 simulated robots on a FleetMove, each node kind is killed once
(SIGKILL) mid-mission. The launcher restarts it; the robots stop or hold (ground truth); no two come
closer than two footprint radii; the mission in progress ends (never stuck) unless its own server
was the one killed; and a new FleetMove afterwards takes every robot to its goal (ground truth
within 2 cm). One launched fleet (ideal plant, odometry poses) for the bridge, navigate server,
fleet planner and dock coordinator; one robot on fused localization for the localization node."""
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
                                 launched_two_robots, send_until_accepted, wait_fleet_hears,
                                 wait_moving, wait_restarted, wait_still)

pytestmark = pytest.mark.timeout(300)
NAMES = ['robot1', 'robot2']
# The robots shuttle two cells along the top aisle and back, one behind the other.
HOME = [cell(0, 0), cell(1, 0)]
AWAY = [cell(2, 0), cell(3, 0)]
GROUP = 'robot1-robot2'


@pytest.fixture(scope='module')
def fleet():
    with launched_two_robots(unique_domain_id(), 400) as (client, launcher):
        client.steps = TruthSteps(client)
        yield client, launcher


def _targets(client: FleetClient, home=HOME, away=AWAY):
    """The configuration the robots are not in (they start at home)."""
    r1 = client.truth['robot1']
    near_home = math.hypot(r1.x - home[0][0], r1.y - home[0][1]) < 0.25
    return away if near_home else home


@pytest.mark.parametrize('node, mission_ends', [
    ('dock_coordinator', True),
    (f'navigate_server[{GROUP}]', True),
    (f'mock_bridge[{GROUP}]', True),
    ('fleet_planner', False),          # its FleetMove dies with it
])
def test_a_node_killed_mid_mission_is_restarted_and_the_fleet_goes_on(fleet, node, mission_ends):
    client, launcher = fleet
    _kill_mid_mission(client, launcher, node, mission_ends)


def _kill_mid_mission(client, launcher, node, mission_ends, home=HOME, away=AWAY,
                      pose_topic=''):
    names = client.robots
    client.reset_gap()
    client.steps.reset()
    start = dict(client.truth)
    goal = client.goal(names, _targets(client, home, away))
    handle = send_until_accepted(client, goal)
    # Far enough that a simulator restarted at the launch's poses would show as a jump.
    wait_moving(client, start, distance_m=0.2 if node.startswith('mock_bridge') else 0.08)
    since = len(launcher.lines)
    pid = current_pid(launcher, node)
    os.kill(pid, signal.SIGKILL)
    killed = time.monotonic()
    client.steps.killed_at(time.time())     # the stamps' clock (ROS time)
    new_pid = wait_restarted(client, launcher, node, since)
    restarted_s = time.monotonic() - killed
    heard_s = None              # when the fleet's readers heard the restarted pose stream
    assert new_pid != pid
    assert f'{node} (pid {pid}) killed by SIGKILL; restarting it' in launcher.output
    if pose_topic:
        # The restarted node's pose stream flows again before the fleet is judged on it.
        from nav_msgs.msg import Odometry
        heard = {n: 0 for n in names}
        for n in names:
            client.node.create_subscription(
                Odometry, f'/{n}/{pose_topic}',
                lambda _m, n=n: heard.__setitem__(n, heard[n] + 1), 10)
        def missing():
            # What the graph shows, to tell a node that is silent from one that is not matched.
            graph = {n: (client.node.count_publishers(f'/{n}/{pose_topic}'),
                         client.node.count_subscribers(f'/{n}/wheel_states')) for n in names}
            return (f'no {pose_topic} after the restart: {heard}; (publishers of the pose, '
                    f'subscribers of wheel_states) per robot: {graph}')
        client.spin_while_not(lambda: all(c >= 25 for c in heard.values()), 60, missing)
        # And the fleet's readers of it hear it, before the mission is judged and the next one
        # sent: each participant discovers a restarted publisher on its own (the fleet planner, the
        # navigate server and a third reader up to 2.4 s apart at load 6), and a navigate server
        # still without a pose refuses the next FleetMove's goal.
        wait_fleet_hears(client, names)
        heard_s = time.monotonic() - killed
    elif node.startswith('mock_bridge'):
        # The restarted bridge's odometry is the pose stream here: the same wait (a navigate server
        # that has not yet discovered it refused the next FleetMove's navigate goal, 2.7 s after
        # the restarted bridge published, while the planner already heard it).
        wait_fleet_hears(client, names)
        heard_s = time.monotonic() - killed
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
    again = client.goal(names, _targets(client, home, away))
    handle = send_until_accepted(client, again)
    assert_at_goals(client, client.result(handle, 120), again)
    assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
    # The simulated world outlived a simulator restart: no robot jumped between two true poses.
    assert client.steps.jumps == [], client.steps.jumps
    print(f'{node}: restarted (pid {new_pid}) and ready {restarted_s:.1f} s after the kill'
          f'{f" (its stream heard by the fleet {heard_s:.1f} s after)" if heard_s else ""}; the '
          f'mission in progress: {outcome}; closest approach {client.min_gap_m:.3f} m; longest '
          f'ground-truth step {client.steps.max_step_m:.3f} m')


def test_a_localization_killed_mid_mission_resumes_where_the_robot_is():
    """Fused localization (one robot, ideal plant): killed mid-move, the robot stops (its pose
    stream ends), the restarted node's estimate starts from its state file plus the motion since,
    not from the launch's initial pose, and the next FleetMove succeeds on ground truth."""
    domain = unique_domain_id()
    # FleetMove alone (no task dispatcher, no dock coordinator: two processes fewer).
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '1', '--noise', 'ideal',
                                         '--no-tasks', '--no-docking'), ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 150)
        client = FleetClient(domain, ['robot1'])
        client.wait_ready()
        client.steps = TruthSteps(client)
        _kill_mid_mission(client, launcher, 'localization[robot1]', True, home=[cell(0, 0)],
                          away=[cell(0, 2)], pose_topic='localization/pose')
        resumed = launcher.wait_for_line(r'resumed from .*robot1 at \((\S+), (\S+),', 5)
        print(f'the restarted localization resumed at ({resumed.group(1)}, {resumed.group(2)})')
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(150))
