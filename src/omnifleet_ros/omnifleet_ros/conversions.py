"""Conversions between omnifleet_core types and ROS messages (planar poses, twists, quaternions)."""
from __future__ import annotations

import math

from geometry_msgs.msg import PoseWithCovarianceStamped, Quaternion
from nav_msgs.msg import Odometry
from omnifleet_interfaces.msg import Waypoint

from omnifleet_core.geometry import Pose2D


def yaw_to_quaternion(yaw_rad: float) -> Quaternion:
    q = Quaternion()
    q.z = math.sin(yaw_rad / 2.0)
    q.w = math.cos(yaw_rad / 2.0)
    return q


def quaternion_to_yaw(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def odometry_to_pose(msg: Odometry) -> Pose2D:
    p = msg.pose.pose
    return Pose2D(p.position.x, p.position.y, quaternion_to_yaw(p.orientation))


def odometry_seed(frame_id: str, pose: Pose2D, stamp) -> PoseWithCovarianceStamped:
    """A re-seed of a bridge's odometry (its ``set_odometry``): ``pose`` in frame ``frame_id`` (the
    robot's ``<robot>/odom``), stamped ``stamp``; no covariance (the bridge does not use one)."""
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose.x), float(pose.y)
    msg.pose.pose.orientation = yaw_to_quaternion(float(pose.theta))
    return msg


def waypoint_to_pose(w: Waypoint) -> Pose2D:
    return Pose2D(w.x, w.y, w.theta)


def pose_to_waypoint(pose: Pose2D) -> Waypoint:
    return Waypoint(x=float(pose.x), y=float(pose.y), theta=float(pose.theta))


def frame_prefix(namespace: str) -> str:
    """'robot1/' for the namespace '/robot1', '' for '/': tf frame prefix of a namespaced robot."""
    ns = namespace.strip('/')
    return f'{ns}/' if ns else ''
