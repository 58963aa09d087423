"""The raw-Odometry pose reader against rclpy's own serializer, and a raw subscription over DDS,
served by an executor or polled."""
from __future__ import annotations

import math
import time

import pytest
import rclpy
from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message

from omnifleet_ros.conversions import odometry_to_pose, yaw_to_quaternion
from omnifleet_ros import cdr
from omnifleet_ros.events_executor import PolledTasksEventsExecutor, events_executor_available
from omnifleet_ros.pose_inbox import PolledSubscription, PoseInbox, odometry_pose_from_cdr
from omnifleet_ros.testing import unique_domain_id

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
frames = st.text(alphabet='abcdefghijklmnopqrstuvwxyz0123456789_/', max_size=40)


def odometry(x, y, yaw, frame, child, sec, nanosec) -> Odometry:
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.position.z = 0.5
    msg.pose.pose.orientation = yaw_to_quaternion(yaw)
    msg.pose.covariance[0] = 7.0
    return msg


@settings(max_examples=300, deadline=None)
@given(finite, finite, st.floats(min_value=-math.pi, max_value=math.pi), frames, frames,
       st.integers(0, 2 ** 31 - 1), st.integers(0, 999_999_999))
def test_the_cdr_reader_agrees_with_rclpy(x, y, yaw, frame, child, sec, nanosec):
    msg = odometry(x, y, yaw, frame, child, sec, nanosec)
    stamp, pose = odometry_pose_from_cdr(serialize_message(msg))
    expected = odometry_to_pose(msg)
    assert pose.x == expected.x and pose.y == expected.y
    assert pose.theta == pytest.approx(expected.theta, abs=1e-12)
    assert stamp == pytest.approx(sec + nanosec * 1e-9, abs=1e-9)


def test_the_fast_path_is_the_one_taken_and_a_truncated_message_is_an_error(monkeypatch):
    data = serialize_message(odometry(1.5, -2.0, 0.3, 'map', 'robot1/base_link', 3, 4))
    calls = []
    monkeypatch.setattr(cdr, 'deserialize_message', lambda *a: calls.append(a))
    stamp, pose = odometry_pose_from_cdr(data)
    assert calls == [], 'this middleware\'s encoding was not read directly'
    assert (pose.x, pose.y, stamp) == (1.5, -2.0, pytest.approx(3.000000004))
    monkeypatch.undo()
    with pytest.raises(Exception):
        odometry_pose_from_cdr(data[:30])


def test_a_raw_subscription_feeds_the_inbox_over_dds():
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    try:
        node = rclpy.create_node('pose_inbox_test', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        heard = []
        inbox = PoseInbox(on_message=heard.append)
        node.create_subscription(Odometry, 'odom', inbox.on_raw, 10, raw=True)
        pub = node.create_publisher(Odometry, 'odom', 10)
        assert inbox.pose is None and math.isnan(inbox.stamp_s)
        end = time.monotonic() + 10.0
        k = 0
        while inbox.count < 3 and time.monotonic() < end:
            k += 1
            pub.publish(odometry(0.1 * k, 2.0, -1.0, 'robot1/odom', 'robot1/base_link', k, 0))
            executor.spin_once(timeout_sec=0.05)
        assert inbox.count >= 3, 'no raw Odometry arrived within 10 s'
        assert inbox.pose.y == 2.0 and inbox.pose.theta == pytest.approx(-1.0)
        assert inbox.pose.x == pytest.approx(0.1 * inbox.stamp_s)
        assert len(heard) == inbox.count and heard[-1] == inbox.received_s
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.parametrize('events', [
    pytest.param(True, marks=pytest.mark.skipif(not events_executor_available(),
                                                reason='rclpy without the EventsExecutor')),
    False])
def test_a_polled_inbox_takes_the_newest_pose_when_read_and_no_executor_takes_it(events):
    """The nodes' executor (either kind) spins the node (its other subscription gets every message) but never
    takes the polled one; reading the inbox takes the newest of the messages meanwhile (a reader of
    depth 1), stamped with its arrival time: between its publish and the read."""
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    try:
        node = rclpy.create_node('pose_inbox_test', context=context)
        executor = (PolledTasksEventsExecutor if events else SingleThreadedExecutor)(context=context)
        executor.add_node(node)
        served = []
        node.create_subscription(Odometry, 'odom', served.append, 10, raw=True)
        heard = []
        inbox = PoseInbox(on_message=heard.append)
        polled = inbox.follow(PolledSubscription(node, Odometry, 'odom', 1))
        assert polled.topic_name == '/odom'
        pub = node.create_publisher(Odometry, 'odom', 10)
        end = time.monotonic() + 10.0
        while pub.get_subscription_count() < 2 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() == 2, 'the two subscriptions did not match in 10 s'
        assert inbox.pose is None and inbox.count == 0
        first_publish = time.monotonic()
        for k in range(1, 6):
            pub.publish(odometry(0.1 * k, 2.0, -1.0, 'robot1/odom', 'robot1/base_link', k, 0))
        while len(served) < 5 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert len(served) == 5, 'the served subscription did not get the 5 messages in 10 s'
        time.sleep(0.01)                     # past POLL_GRAIN_S since the read above
        assert inbox.stamp_s == 5.0 and inbox.pose.x == pytest.approx(0.5)
        assert inbox.count == 1 and len(heard) == 1      # depth 1: the newest only
        assert first_publish <= inbox.received_s <= time.monotonic()
        assert heard[-1] == inbox.received_s
        polled.destroy()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
