"""nav_msgs/Odometry of a planar robot written straight into its serialized (CDR) bytes.

A simulator hosting many robots publishes an Odometry per robot per step (50 Hz); rclpy's own path
(fill a Python message, convert it to C, serialize) costs about 40 us per message here, publishing
ready bytes about 17 us (measured with two subscribers, bench notes in docs/scaling.md).
:class:`OdometryWriter` keeps one serialized template per topic, made by rclpy's serializer from a
message whose varying fields hold unique marker values, finds each field's byte offset by its marker,
and then only packs the values that change (stamp, planar pose, planar twist, the x/y/yaw variances)
into a copy of the template. The bytes are exactly those rclpy would produce for the same message
(the tests compare them), so subscribers cannot tell the difference.
"""
from __future__ import annotations

import math
import struct

from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

_D = struct.Struct('<d')
_STAMP = struct.Struct('<iI')
# Field -> marker: unlikely doubles (each distinct) whose little-endian bytes locate the field.
_MARKERS = {'x': 1.0e-301, 'y': 2.0e-301, 'qz': 3.0e-301, 'qw': 4.0e-301, 'vx': 5.0e-301,
            'vy': 6.0e-301, 'wz': 7.0e-301, 'var_x': 8.0e-301, 'var_y': 9.0e-301,
            'var_yaw': 1.1e-300}
_ORDER = ('x', 'y', 'qz', 'qw', 'vx', 'vy', 'wz', 'var_x', 'var_y', 'var_yaw')
_SEC, _NANOSEC = 1_234_567_891, 987_654_321


class OdometryWriter:
    """Serialized Odometry messages of one (frame_id, child_frame_id): see the module docstring.

    Covariance: x and y position variance, yaw variance; z, roll and pitch 1e6 (not estimated);
    everything else 0, as the simulator's messages always were.
    """

    def __init__(self, frame_id: str, child_frame_id: str):
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = _SEC, _NANOSEC
        msg.header.frame_id, msg.child_frame_id = frame_id, child_frame_id
        m = _MARKERS
        msg.pose.pose.position.x, msg.pose.pose.position.y = m['x'], m['y']
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = m['qz'], m['qw']
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = m['vx'], m['vy']
        msg.twist.twist.angular.z = m['wz']
        cov = msg.pose.covariance
        cov[0], cov[7], cov[35] = m['var_x'], m['var_y'], m['var_yaw']
        cov[14] = cov[21] = cov[28] = 1e6
        data = serialize_message(msg)
        self._offsets = {}
        for name, marker in m.items():
            packed = _D.pack(marker)
            at = data.find(packed)
            if at < 0 or data.find(packed, at + 1) >= 0:
                raise RuntimeError(f'Odometry serialization: field {name} not found exactly once')
            self._offsets[name] = at
        stamp = _STAMP.pack(_SEC, _NANOSEC)
        self._stamp_at = data.find(stamp)
        if self._stamp_at < 0:
            raise RuntimeError('Odometry serialization: header stamp not found')
        self._template = bytearray(data)
        self._at = tuple(self._offsets[k] for k in _ORDER)

    def serialize(self, sec: int, nanosec: int, x: float, y: float, yaw: float, vx: float,
                  vy: float, wz: float, var_xy: float, var_yaw: float) -> bytes:
        """The serialized message: header stamp, pose (x [m], y [m], yaw [rad]), body twist
        (vx, vy [m/s], wz [rad/s]), variances of x and y [m^2] and of yaw [rad^2]."""
        buf = self._template
        _STAMP.pack_into(buf, self._stamp_at, sec, nanosec)
        values = (x, y, math.sin(yaw / 2.0), math.cos(yaw / 2.0), vx, vy, wz, var_xy, var_xy,
                  var_yaw)
        for at, value in zip(self._at, values):
            _D.pack_into(buf, at, value)
        return bytes(buf)
