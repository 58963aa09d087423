"""A mock_bridge whose robots report at odom_rate_hz below its step rate (publish_rate_hz): odom,
wheel_states and imu come at that rate, each covering the steps since the last (wheel speeds over
the whole interval, the gyro's mean over it), while the plant steps and ground truth keep the step
rate; the odometry still agrees with the truth. A rate above the step rate is refused by name."""
from __future__ import annotations

import math
import statistics
import time

import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState

from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, node_command, ros_env, unique_domain_id

TURN_RAD_S = 0.5
FORWARD_M_S = 0.1


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


@pytest.mark.timeout(120)
def test_odometry_at_25_hz_from_a_50_hz_world():
    domain = unique_domain_id()
    bridge = Process(node_command('mock_bridge', '-r', '__ns:=/robot1', '-p', 'noise_profile:=ideal',
                                  '-p', 'initial_poses:=[1.0, 1.0, 0.0]', '-p', 'publish_rate_hz:=50.0',
                                  '-p', 'odom_rate_hz:=25.0'), ros_env(domain), 'mock_bridge')
    session = None
    try:
        bridge.wait_for_line(r': ready', 60)
        session = RosSession('odom_rate_probe', domain, spin_period_s=0.01)
        got: dict[str, list] = {'odom': [], 'wheel_states': [], 'imu': [], 'ground_truth': []}
        for topic, kind in (('odom', Odometry), ('wheel_states', JointState), ('imu', Imu),
                            ('ground_truth', Odometry)):
            session.node.create_subscription(kind, f'/robot1/{topic}', got[topic].append, 200)
        pub = session.node.create_publisher(Twist, '/robot1/cmd_vel', 10)
        session.spin_while_not(lambda: pub.get_subscription_count() > 0 and all(got.values()), 30,
                               'the bridge\'s cmd_vel and its four streams')
        command = Twist()
        command.linear.x, command.angular.z = FORWARD_M_S, TURN_RAD_S
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            pub.publish(command)
            session.spin_for(0.05)
        start = time.monotonic()           # the readings of the last second, at speed
        for topic in got:
            got[topic] = [m for m in got[topic] if _stamp(m) > _stamp(got[topic][-1]) - 1.0]
        pub.publish(Twist())
        session.spin_for(0.3)
        assert time.monotonic() - start < 5.0

        def median_period(msgs) -> float:
            stamps = [_stamp(m) for m in msgs]
            return statistics.median(b - a for a, b in zip(stamps, stamps[1:]))
        # At most 25 Hz (the steps at 50 Hz; on a busy machine they come late, and each late step
        # reports), while ground truth comes at every step.
        for topic in ('odom', 'wheel_states', 'imu'):
            period = median_period(got[topic])
            assert period >= 0.036, f'{topic} every {period:.3f} s: faster than 25 Hz'
        assert len(got['ground_truth']) > len(got['odom'])
        # Each reading covers its whole interval: speeds and the gyro's mean at the commanded turn.
        assert statistics.median(m.twist.twist.angular.z for m in got['odom']) == pytest.approx(
            TURN_RAD_S, rel=0.05)
        assert statistics.median(m.twist.twist.linear.x for m in got['odom']) == pytest.approx(
            FORWARD_M_S, rel=0.05)
        assert statistics.median(m.angular_velocity.z for m in got['imu']) == pytest.approx(
            TURN_RAD_S, rel=0.05)
        # The odometry (ideal plant) follows the truth: both started at the same pose.
        odom, truth = odometry_to_pose(got['odom'][-1]), odometry_to_pose(got['ground_truth'][-1])
        dt = _stamp(got['ground_truth'][-1]) - _stamp(got['odom'][-1])
        assert abs(dt) <= 0.04
        assert math.hypot(odom.x - truth.x, odom.y - truth.y) < 0.01 + FORWARD_M_S * abs(dt)
        assert abs(math.remainder(odom.theta - truth.theta, math.tau)) < 0.01 + TURN_RAD_S * abs(dt)
    finally:
        if session is not None:
            session.close()
        assert bridge.stop(timeout_s=10) == 0


@pytest.mark.timeout(60)
def test_an_odometry_rate_above_the_step_rate_is_refused_by_name():
    bridge = Process(node_command('mock_bridge', '-r', '__ns:=/robot1', '-p', 'publish_rate_hz:=50.0',
                                  '-p', 'odom_rate_hz:=60.0'), ros_env(unique_domain_id()),
                     'mock_bridge')
    try:
        assert bridge.proc.wait(timeout=30) != 0
        assert 'odom_rate_hz: must be 0 (= publish_rate_hz) or in (0, 50] Hz' in bridge.output
    finally:
        bridge.stop(timeout_s=10)
