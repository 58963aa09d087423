"""The CDR readers and templates of omnifleet_ros.cdr against rclpy's own serializer (the written
bytes are compared as rclpy decodes them, and by length: CDR padding carries no data, and rclpy's
serializer leaves it as it finds it)."""
from __future__ import annotations

import math

import pytest
from geometry_msgs.msg import Twist
from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Imu, JointState

from omnifleet_ros import cdr
from omnifleet_ros.cdr import imu_yaw_rate_from_cdr, joint_positions_from_cdr, twist_from_cdr
from omnifleet_ros.odometry_cdr import OdometryWriter
from omnifleet_ros.robot_streams import RobotStreams

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
frames = st.text(alphabet='abcdefghijklmnopqrstuvwxyz0123456789_/', max_size=40)
stamps = st.tuples(st.integers(0, 2 ** 31 - 1), st.integers(0, 999_999_999))


@settings(max_examples=200, deadline=None)
@given(frames, st.lists(frames, max_size=4), st.lists(finite, max_size=5),
       st.lists(finite, max_size=3), stamps)
def test_joint_positions_are_rclpys(frame, names, positions, velocities, stamp):
    msg = JointState()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.name, msg.position, msg.velocity = names, positions, velocities
    t, read = joint_positions_from_cdr(serialize_message(msg))
    assert read == tuple(positions)
    assert t == pytest.approx(stamp[0] + stamp[1] * 1e-9, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(frames, finite, finite, stamps)
def test_imu_yaw_rate_and_twist_are_rclpys(frame, wz, other, stamp):
    msg = Imu()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = other, -other, wz
    msg.orientation_covariance[8] = other
    msg.linear_acceleration.x = other
    t, rate = imu_yaw_rate_from_cdr(serialize_message(msg))
    assert rate == wz
    assert t == pytest.approx(stamp[0] + stamp[1] * 1e-9, abs=1e-9)
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.linear.z = wz, other, 7.0
    twist.angular.x, twist.angular.z = 8.0, -wz
    assert twist_from_cdr(serialize_message(twist)) == (wz, other, -wz)


def test_the_fast_paths_are_taken_and_a_truncated_message_is_an_error(monkeypatch):
    js = JointState(name=['robot1/wheel1', 'robot1/wheel2', 'robot1/wheel3'],
                    position=[1.0, 2.0, 3.0], velocity=[0.0, 0.0, 0.0])
    imu = Imu()
    imu.angular_velocity.z = 0.25
    twist = Twist()
    twist.angular.z = 0.5
    data = [serialize_message(m) for m in (js, imu, twist)]
    calls = []
    monkeypatch.setattr(cdr, 'deserialize_message', lambda *a: calls.append(a))
    assert joint_positions_from_cdr(data[0])[1] == (1.0, 2.0, 3.0)
    assert imu_yaw_rate_from_cdr(data[1])[1] == 0.25
    assert twist_from_cdr(data[2]) == (0.0, 0.0, 0.5)
    assert calls == [], 'this middleware\'s encoding was not read directly'
    monkeypatch.undo()
    for reader, d in zip((joint_positions_from_cdr, imu_yaw_rate_from_cdr, twist_from_cdr), data):
        with pytest.raises(Exception):
            reader(d[:20])


class _Publisher:
    def __init__(self):
        self.sent = []

    def publish(self, data):
        self.sent.append(data)

    def get_subscription_count(self):
        return 1


class _Node:
    """Just enough of a node for RobotStreams: publishers that keep what they are given."""

    def create_publisher(self, msg_type, topic, qos, **kwargs):
        return _Publisher()


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(['', 'robot1/', 'robot_12/']), stamps, st.lists(finite, min_size=7,
                                                                          max_size=7))
def test_the_bridge_streams_are_rclpys_bytes(frame, stamp, v):
    streams = RobotStreams(_Node(), frame, frame)
    sec, nanosec = stamp

    class Stamp:
        pass
    s = Stamp()
    s.sec, s.nanosec = sec, nanosec
    streams.wheels(s, v[0:3], v[3:6])
    streams.gyro(s, v[6], abs(v[0]))
    js = JointState()
    js.header.stamp.sec, js.header.stamp.nanosec = sec, nanosec
    js.name = [f'{frame}wheel{i}' for i in (1, 2, 3)]
    js.position, js.velocity = v[0:3], v[3:6]
    imu = Imu()
    imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nanosec
    imu.header.frame_id = f'{frame}base_link'
    imu.orientation_covariance[0] = imu.linear_acceleration_covariance[0] = -1.0
    imu.angular_velocity.z = v[6]
    imu.angular_velocity_covariance[8] = abs(v[0])
    for sent, msg in ((streams.wheel_pub.sent, js), (streams.imu_pub.sent, imu)):
        assert len(sent) == 1 and deserialize_message(sent[0], type(msg)) == msg
        # The bag reader of the demo's report takes them (it refuses a padded end).
        back = TYPESTORE.deserialize_cdr(sent[0], f'sensor_msgs/msg/{type(msg).__name__}')
        assert back.header.stamp.sec == sec and back.header.stamp.nanosec == nanosec
    assert list(TYPESTORE.deserialize_cdr(streams.wheel_pub.sent[0],
                                          'sensor_msgs/msg/JointState').position) == v[0:3]


@settings(max_examples=100, deadline=None)
@given(stamps, st.lists(finite, min_size=6, max_size=6), st.lists(finite, min_size=9, max_size=9))
def test_the_fused_pose_with_its_covariance_is_rclpys(stamp, v, cov):
    writer = OdometryWriter('map', 'robot1/base_link')
    cov3 = [cov[0:3], cov[3:6], cov[6:9]]
    data = writer.serialize_covariance(*stamp, v[0], v[1], v[2], v[3], v[4], v[5], cov3)
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id, msg.child_frame_id = 'map', 'robot1/base_link'
    msg.pose.pose.position.x, msg.pose.pose.position.y = v[0], v[1]
    msg.pose.pose.orientation.z = math.sin(v[2] / 2.0)
    msg.pose.pose.orientation.w = math.cos(v[2] / 2.0)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.angular.z = v[3:6]
    for a, i in enumerate((0, 1, 5)):
        for b, j in enumerate((0, 1, 5)):
            msg.pose.covariance[6 * i + j] = cov3[a][b]
    msg.pose.covariance[14] = msg.pose.covariance[21] = msg.pose.covariance[28] = 1e6
    assert deserialize_message(data, Odometry) == msg
    back = TYPESTORE.deserialize_cdr(data, 'nav_msgs/msg/Odometry')
    assert back.pose.pose.position.x == v[0] and list(back.pose.covariance[:2]) == cov[:2]
