"""The localization node over real DDS: mock_bridge (imu, fiducials) -> localization -> navigate_server."""
from __future__ import annotations

import contextlib
import math

import pytest
from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry

from omnifleet_core.tracking import drive_compensation_options
from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.params import drive_arguments
from omnifleet_ros.testing import Process, node_command, ros_env, unique_domain_id
from ros_client import RobotClient

pytestmark = pytest.mark.timeout(240)


@contextlib.contextmanager
def localized_robot(believed: str):
    """mock_bridge (realistic noise, seed 3) with robot1 at (0.25, 0.25, 0), a localization node
    that believes it is at ``believed``, a navigate server on the fused pose, and a client that
    records the fused poses: yields (client, fused poses) once all are up."""
    domain = unique_domain_id()
    env = ros_env(domain)
    procs = [
        Process(node_command('mock_bridge', '-r', '__ns:=/robot1', '-p', 'noise_profile:=realistic',
                             '-p', 'seed:=3', '-p', 'initial_poses:=[0.25, 0.25, 0.0]'), env,
                'mock_bridge'),
        Process(node_command('localization_node', '-r', '__ns:=/robot1',
                             '-p', f'initial_poses:={believed}'), env, 'localization'),
        Process(node_command('navigate_server', '-r', '__ns:=/robot1',
                             '-p', 'pose_topic:=localization/pose',         # the realistic plant
                             *drive_arguments(drive_compensation_options('realistic'), 'drive_')),
                env, 'navigate_server'),
    ]
    client = RobotClient(domain)
    fused = []
    client.node.create_subscription(Odometry, '/robot1/localization/pose', fused.append, 50)
    try:
        for p in procs:
            p.wait_for_line(r': ready', 60)
        client.wait_ready()
        # Discovery of the localization node's publisher can lag on a busy machine: wait for it.
        client.spin_while_not(lambda: fused, 30.0, 'no fused pose published')
        yield client, fused, procs[1]
    finally:
        client.close()
        for p in reversed(procs):
            p.stop()
        for p in procs:
            print(f'--- {p.name}:\n' + p.output_tail(30))


def test_navigate_on_the_fused_pose_matches_ground_truth():
    with localized_robot('[0.25, 0.25, 0.0]') as (client, fused, _):
        client.spin_for(2.0)                              # at rest: the gyro bias settles
        cov = fused[-1].pose.covariance
        assert fused[-1].header.frame_id == 'map'
        assert 0 < cov[0] < 1e-4 and 0 < cov[35] < 1e-4 and cov[1] == cov[6]
        # Along a row of floor codes and back up a column: 2.5 m.
        handle = client.send(client.goal([(1.75, 0.25, 0.0), (1.75, 1.25, 0.0)]))
        assert handle.accepted
        response = client.result(handle, 120)
        assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
        truth = client.fresh_truth()
        estimate = odometry_to_pose(fused[-1])
        assert math.hypot(truth.x - 1.75, truth.y - 1.25) < 0.02
        assert estimate.distance_to(truth) < 0.01
        sigma = math.sqrt(fused[-1].pose.covariance[0] + fused[-1].pose.covariance[7])
        assert estimate.distance_to(truth) < max(4 * sigma, 0.002)


def test_a_robot_started_with_a_wrong_heading_relocalizes_on_the_codes():
    # The localization node is told the robot faces 0.04 rad (2.3 deg) to the left of where it
    # does, and is sure of it: the codes disagree. Driving along the row, the second code confirms
    # the first: the node re-localizes (and says so), and the robot ends where it was sent.
    with localized_robot('[0.25, 0.25, 0.04]') as (client, fused, localization):
        client.spin_for(1.0)
        handle = client.send(client.goal([(1.75, 0.25, 0.0)]))
        assert handle.accepted
        response = client.result(handle, 120)
        assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
        localization.wait_for_line(r'robot1: lost, re-localized on code \(1, 0\)', 5)
        # Arrived within the goal's 10 mm on the fused pose, which is within 5 mm of the truth.
        truth = client.fresh_truth()
        assert odometry_to_pose(fused[-1]).distance_to(truth) < 0.005
        assert math.hypot(truth.x - 1.75, truth.y - 0.25) < 0.015, truth
