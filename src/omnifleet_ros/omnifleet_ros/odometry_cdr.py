"""nav_msgs/Odometry of a planar robot written straight into its serialized (CDR) bytes.

A simulator hosting many robots publishes an Odometry per robot per step (50 Hz), and the
localization a fused pose at pose_rate_hz (25 Hz); rclpy's own path (fill a Python message, convert it to
C, serialize) costs about 40 us per message here, publishing ready bytes about 17 us (measured with
two subscribers, bench notes in docs/scaling.md). :class:`OdometryWriter` keeps one serialized
template per topic (omnifleet_ros.cdr.CdrTemplate: made by rclpy's serializer from a message whose
varying fields hold unique marker values) and then only packs the values that change (stamp, planar
pose, planar twist, the covariance of x, y and yaw) into a copy of it. The bytes are exactly those
rclpy would produce for the same message (the tests compare them), so subscribers cannot tell the
difference.
"""
from __future__ import annotations

import math

from nav_msgs.msg import Odometry

from omnifleet_ros.cdr import MARK_NANOSEC, MARK_SEC, CdrTemplate, marker

# Pose covariance (row-major 6 x 6 of x, y, z, roll, pitch, yaw): the entries of x, y and yaw.
_PLANAR = ((0, 0), (0, 1), (0, 5), (1, 0), (1, 1), (1, 5), (5, 0), (5, 1), (5, 5))


class OdometryWriter:
    """Serialized Odometry messages of one (frame_id, child_frame_id): see the module docstring.

    Covariance: the 3 x 3 of x, y and yaw (:meth:`serialize`: the variances only, the rest 0, as the
    bridges' odometry); z, roll and pitch 1e6 (not estimated); everything else 0.
    """

    def __init__(self, frame_id: str, child_frame_id: str):
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = MARK_SEC, MARK_NANOSEC
        msg.header.frame_id, msg.child_frame_id = frame_id, child_frame_id
        pose, twist = msg.pose.pose, msg.twist.twist
        (pose.position.x, pose.position.y, pose.orientation.z, pose.orientation.w,
         twist.linear.x, twist.linear.y, twist.angular.z) = (marker(k) for k in range(7))
        cov = msg.pose.covariance
        for k, (a, b) in enumerate(_PLANAR):
            cov[6 * a + b] = marker(7 + k)
        cov[14] = cov[21] = cov[28] = 1e6
        self._template = CdrTemplate(msg, 7 + len(_PLANAR))

    def serialize(self, sec: int, nanosec: int, x: float, y: float, yaw: float, vx: float,
                  vy: float, wz: float, var_xy: float, var_yaw: float) -> bytes:
        """The serialized message: header stamp, pose (x [m], y [m], yaw [rad]), body twist
        (vx, vy [m/s], wz [rad/s]), variances of x and y [m^2] and of yaw [rad^2]."""
        return self._template.serialize(sec, nanosec, (
            x, y, math.sin(yaw / 2.0), math.cos(yaw / 2.0), vx, vy, wz,
            var_xy, 0.0, 0.0, 0.0, var_xy, 0.0, 0.0, 0.0, var_yaw))

    def serialize_covariance(self, sec: int, nanosec: int, x: float, y: float, yaw: float,
                             vx: float, vy: float, wz: float, cov3) -> bytes:
        """As :meth:`serialize`, with the whole 3 x 3 covariance ``cov3`` of (x, y, yaw)."""
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = cov3
        return self._template.serialize(sec, nanosec, (
            x, y, math.sin(yaw / 2.0), math.cos(yaw / 2.0), vx, vy, wz,
            c00, c01, c02, c10, c11, c12, c20, c21, c22))
