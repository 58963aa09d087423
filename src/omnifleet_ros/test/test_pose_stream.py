"""The fleet copy of a pose stream (omnifleet_ros.pose_stream) over DDS: a bridge's 50 Hz odometry
reaches the fleet's readers at 10 Hz, the same messages, also when only the copy is listened to."""
from __future__ import annotations

import random
import time

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry

from omnifleet_core.geometry import Pose2D
from omnifleet_ros import qos
from omnifleet_ros.pose_inbox import odometry_pose_from_cdr
from omnifleet_ros.pose_stream import FLEET_POSE_RATE_HZ, fleet_topic
from omnifleet_ros.robot_streams import RobotStreams
from omnifleet_ros.testing import dds_node


def _spin_until(executor, done, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > end:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def _matched(executor, streams, heard: list, t: float) -> float:
    """Publish odometry (stamps from ``t`` on, 0.1 s apart) until the reader heard one (discovery
    done both ways); returns the last stamp."""
    end = time.monotonic() + 10.0
    while not heard:
        assert time.monotonic() < end, 'the reader never matched'
        t += 0.1
        streams.odometry(Time(sec=int(t), nanosec=int((t % 1) * 1e9)), Pose2D(), (0.0, 0.0, 0.0), 0.0)
        _spin_until(executor, lambda: bool(heard), 0.1)
    heard.clear()
    return t


def test_a_bridge_sends_its_odometry_to_the_fleet_at_10_hz():
    assert fleet_topic('/robot1/odom') == '/robot1/odom/fleet'
    assert fleet_topic('localization/pose') == 'localization/pose/fleet'
    with dds_node('pose_stream_test') as (node, executor):
        streams = RobotStreams(node, 'robot1/', 'robot1/', track_listeners=True)
        fleet, full = [], []
        # The fleet planner's reader only: the bridge must publish odometry for it alone.
        node.create_subscription(Odometry, '/robot1/odom/fleet', fleet.append,
                                 qos.profile('odom_fleet', 'fleet'), raw=True)
        assert _spin_until(executor, lambda: streams.odom.fleet_pub.get_subscription_count() > 0, 10)
        streams.check_listeners()
        t = _matched(executor, streams, fleet, 1000.0)
        rng = random.Random(3)
        sent = []
        for k in range(150):              # 3 s of 50 Hz readings, stamps 20 +- 5 ms apart
            t += 0.02 + rng.uniform(-0.005, 0.005)
            sec, nanosec = int(t), int(round((t - int(t)) * 1e9)) % 1_000_000_000
            pose = Pose2D(0.01 * k, -0.5, 0.001 * k)
            streams.odometry(Time(sec=sec, nanosec=nanosec), pose, (0.1, 0.0, 0.0), 0.01 * k)
            sent.append((sec + nanosec * 1e-9, pose))
            executor.spin_once(timeout_sec=0.0)
        span_s = sent[-1][0] - sent[0][0]
        expected = span_s * FLEET_POSE_RATE_HZ
        assert _spin_until(executor, lambda: len(fleet) >= int(expected), 10), len(fleet)
        executor.spin_once(timeout_sec=0.2)
        assert abs(len(fleet) - expected) <= 2, (len(fleet), expected)
        taken = [odometry_pose_from_cdr(bytes(m)) for m in fleet]
        by_stamp = dict(sent)
        for stamp, pose in taken:          # each one a message of the full stream, unchanged
            match = min(by_stamp, key=lambda s: abs(s - stamp))
            assert abs(match - stamp) < 1e-6 and by_stamp[match].x == pose.x
        gaps = [b[0] - a[0] for a, b in zip(taken, taken[1:])]
        assert max(gaps) < 1.5 / FLEET_POSE_RATE_HZ, gaps

        # The full stream goes on at every reading for its own readers (the navigate server's).
        node.create_subscription(Odometry, '/robot1/odom', full.append,
                                 qos.profile('odom', 'follower'), raw=True)
        assert _spin_until(executor, lambda: streams.odom.pub.get_subscription_count() > 0, 10)
        streams.check_listeners()
        t = _matched(executor, streams, full, t)
        for k in range(20):                # each one taken before the next (a reader queue of 10)
            t += 0.02
            streams.odometry(Time(sec=int(t), nanosec=int((t % 1) * 1e9)), Pose2D(), (0.0, 0.0, 0.0),
                             0.0)
            assert _spin_until(executor, lambda: len(full) > k, 5), (k, len(full))
