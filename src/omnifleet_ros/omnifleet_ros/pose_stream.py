"""A robot's followed pose stream and its fleet copy, published in one place.

Every pose stream that others follow (a bridge's wheel odometry ``<robot>/odom``, 50 Hz; the
localization's fused ``<robot>/localization/pose``, 25 Hz; a latched pair's ``<pair>/odom`` from its
bridge) goes out on its topic and, about FLEET_POSE_RATE_HZ times a second of its stamps
(omnifleet_core.sampling.RateDivider), also on ``<topic>/fleet``: the same bytes. The navigate
servers (20 Hz control, the newest pose at every tick) follow the full stream; the fleet planner and
the task dispatcher, which act at 10 Hz or less and take the newest pose when they read it
(pose_inbox.PolledSubscription), follow the copy. DDS delivers every message to every matched reader,
each delivery a wake-up of the reader's receive thread, so this cuts a robot's pose deliveries on
odometry from 150 a second (50 Hz to three followers) to 70.
"""
from __future__ import annotations

from nav_msgs.msg import Odometry

from omnifleet_core.sampling import RateDivider
from omnifleet_ros import qos

FLEET_POSE_RATE_HZ = 10.0     # the fleet planner's supervision tick


def fleet_topic(pose_topic: str) -> str:
    """The fleet copy of a pose topic: '/robot1/odom' -> '/robot1/odom/fleet' (relative names too)."""
    return f'{pose_topic.rstrip("/")}/fleet'


class PosePublisher:
    """Publishes serialized nav_msgs/Odometry on ``name`` (table key ``key``: 'odom' or 'pose') and
    its fleet copy (module docstring)."""

    def __init__(self, node, name: str, key: str):
        self.node = node
        self.pub = qos.publisher(node, Odometry, name, key)
        self.fleet_pub = qos.publisher(node, Odometry, fleet_topic(name), qos.fleet_key(key))
        self._fleet_rate = RateDivider(FLEET_POSE_RATE_HZ)

    def publish(self, data: bytes, sec: int, nanosec: int) -> None:
        """One pose message (its bytes) stamped (sec, nanosec)."""
        self.pub.publish(data)
        if self._fleet_rate.due(sec + nanosec * 1e-9):
            self.fleet_pub.publish(data)

    def destroy(self) -> None:
        self.node.destroy_publisher(self.pub)
        self.node.destroy_publisher(self.fleet_pub)
