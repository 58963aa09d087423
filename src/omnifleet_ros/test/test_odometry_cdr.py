"""OdometryWriter's bytes decode to the same message as rclpy's own serialization of it (byte for byte
but for CDR padding, which carries no data)."""
from __future__ import annotations

import math
import timeit

from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message

from omnifleet_core.geometry import Pose2D
from omnifleet_ros.odometry_cdr import OdometryWriter

def fill_odometry(msg: Odometry, pose: Pose2D, twist, var_xy: float, var_yaw: float) -> None:
    """The reference: the same fields set on rclpy's own message."""
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose.x), float(pose.y)
    q = msg.pose.pose.orientation
    q.x = q.y = 0.0
    q.z, q.w = math.sin(pose.theta / 2.0), math.cos(pose.theta / 2.0)
    cov = msg.pose.covariance
    cov[0] = cov[7] = var_xy
    cov[14] = cov[21] = cov[28] = 1e6
    cov[35] = var_yaw
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(twist[0]), float(twist[1])
    msg.twist.twist.angular.z = float(twist[2])


value = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
frames = st.text(alphabet='abcdefghijklmnopqrstuvwxyz0123456789_/', max_size=30)


@settings(max_examples=200, deadline=None)
@given(frames, frames, st.integers(0, 2 ** 31 - 1), st.integers(0, 999_999_999), value, value,
       value, value, value, value, st.floats(0, 10), st.floats(0, 10))
def test_the_bytes_are_rclpys(frame, child, sec, nanosec, x, y, yaw, vx, vy, wz, var_xy, var_yaw):
    writer = OdometryWriter(frame, child)
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    fill_odometry(msg, Pose2D(x, y, yaw), (vx, vy, wz), var_xy, var_yaw)
    data = writer.serialize(sec, nanosec, x, y, yaw, vx, vy, wz, var_xy, var_yaw)
    reference = serialize_message(msg)
    assert len(data) == len(reference)
    back = deserialize_message(data, Odometry)
    assert back == deserialize_message(reference, Odometry) == msg
    assert (back.pose.pose.position.x, back.twist.twist.angular.z, back.pose.covariance[35]) == \
        (x, wz, var_yaw)


def test_a_writer_is_reused_message_after_message_and_is_fast():
    writer = OdometryWriter('robot1/odom', 'robot1/base_link')
    first = writer.serialize(1, 2, 0.5, 0.25, 0.1, 0.0, 0.0, 0.0, 1e-6, 1e-6)
    second = writer.serialize(3, 4, -0.5, 0.75, -3.0, 0.2, -0.1, 0.4, 2e-6, 3e-6)
    assert deserialize_message(first, Odometry).pose.pose.position.x == 0.5
    msg = deserialize_message(second, Odometry)
    assert (msg.header.stamp.sec, msg.pose.pose.position.y, msg.pose.covariance[7]) == (3, 0.75, 2e-6)
    # Not a timing test of the machine: the writer must not be slower than rclpy's serializer.
    template = deserialize_message(second, Odometry)
    ours = min(timeit.repeat(lambda: writer.serialize(3, 4, 1.0, 2.0, 0.3, 0, 0, 0, 1e-6, 1e-6),
                             number=200, repeat=5))
    theirs = min(timeit.repeat(lambda: serialize_message(template), number=200, repeat=5))
    assert ours < theirs, (ours, theirs)
