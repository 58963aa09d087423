"""TF (REP 105) and robot descriptions on the wire: /tf, /tf_static, /<robot>/robot_description.

The frames (omnifleet_core.description): ``map`` -> ``<robot>/odom`` (localization: the correction
that makes the chain give the fused pose) -> ``<robot>/base_link`` (the bridge: wheel odometry) ->
``<robot>/wheelN_link`` (the bridge: the wheel angles of wheel_states) and the fixed sensor and latch
links (the bridge, on /tf_static); a latched pair's ``<a>_<b>/base_link`` hangs from
``<robot_a>/base_link`` (dock_coordinator). Every stamp is that of the data the transform describes.

A node hosting many robots publishes one tf2_msgs/TFMessage per tick for all of them. Building one
rclpy message of 4 x 25 transforms 50 times a second would cost more than the simulation, so
:class:`TransformsWriter` writes the CDR bytes itself, as odometry_cdr does for Odometry: one template
serialized by rclpy (its varying fields holding unique markers), the offsets of each transform's stamp
and its seven doubles found by their markers, and per tick only these packed into a copy.
"""
from __future__ import annotations

import struct
import time
from typing import Iterable, Sequence

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from omnifleet_core import description
from omnifleet_core.description import Transform
from omnifleet_core.geometry import Pose2D
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_ros import qos

TF_TOPIC = '/tf'
TF_STATIC_TOPIC = '/tf_static'
# As tf2_ros: /tf reliable with a deep queue, /tf_static and the descriptions latched (qos.py).
TF_QOS = qos.profile('tf')
LISTENER_CHECK_S = 0.5

_STAMP = struct.Struct('<iI')
_SEVEN = struct.Struct('<7d')


def seconds_to_stamp(t_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a time [s]: the one conversion of a float clock to a ROS stamp."""
    ns = int(round(t_s * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def transform_stamped(parent: str, child: str, sec: int, nanosec: int,
                      t: Transform) -> TransformStamped:
    msg = TransformStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(sec), int(nanosec)
    msg.header.frame_id, msg.child_frame_id = parent, child
    tr, q = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w = (float(v) for v in t)
    return msg


def correction(fused: Pose2D, odom: Pose2D) -> Pose2D:
    """map -> odom: the pose of the odom frame in the map, such that it composed with the odometry
    (odom -> base_link) gives the fused pose (map -> base_link)."""
    return fused.compose(Pose2D().relative_to(odom))


class TransformsWriter:
    """Serialized TFMessages of a fixed list of (parent, child) frames: see the module docstring."""

    def __init__(self, frames: Sequence[tuple[str, str]]):
        if not frames:
            raise ValueError('TransformsWriter: no frames')
        msg = TFMessage()
        markers = []
        for k, (parent, child) in enumerate(frames):
            values = tuple((7 * k + j + 1) * 1.0e-300 for j in range(7))
            markers.append(values)
            msg.transforms.append(transform_stamped(parent, child, 1_000_000_000 + k,
                                                    900_000_000 + k, values))
        data = serialize_message(msg)
        self._stamp_at, self._values_at = [], []
        for k, values in enumerate(markers):
            stamp = _STAMP.pack(1_000_000_000 + k, 900_000_000 + k)
            seven = _SEVEN.pack(*values)
            at_stamp, at_values = data.find(stamp), data.find(seven)
            if at_stamp < 0 or at_values < 0 or data.find(seven, at_values + 1) >= 0:
                raise RuntimeError(f'TFMessage serialization: transform {k} not found exactly once')
            self._stamp_at.append(at_stamp)
            self._values_at.append(at_values)
        self._template = bytearray(data)
        self.frames = list(frames)

    def serialize(self, stamps: Sequence[tuple[int, int]], transforms: Iterable[Transform]) -> bytes:
        """The message: transform k stamped ``stamps[k]`` (or ``stamps[0]`` for all when it holds
        one), with translation [m] and rotation (unit quaternion) ``transforms[k]``."""
        buf = self._template
        one = len(stamps) == 1
        for k, t in enumerate(transforms):
            sec, nanosec = stamps[0] if one else stamps[k]
            _STAMP.pack_into(buf, self._stamp_at[k], sec, nanosec)
            _SEVEN.pack_into(buf, self._values_at[k], *t)
        return bytes(buf)


class RobotFrames:
    """What a bridge publishes of its robots' frames: each robot's URDF (latched, on
    ``<topic prefix>robot_description``), its fixed links once on /tf_static, and per tick one
    TFMessage with every robot's odom -> base_link and wheel joints (built only while /tf has a
    subscriber, checked every 0.5 s)."""

    def __init__(self, node: Node, robots: Sequence[tuple[str, str]],
                 params: RobotParams = DEFAULT_ROBOT):
        """``robots``: (frame prefix, topic prefix) per robot, e.g. ('robot1/', 'robot1/')."""
        self.params = params
        self.tf_pub = qos.publisher(node, TFMessage, TF_TOPIC, 'tf')
        self.static_pub = qos.publisher(node, TFMessage, TF_STATIC_TOPIC, 'tf_static')
        self.description_pubs = []
        frames = []
        static = TFMessage()
        stamp = node.get_clock().now().to_msg()
        for frame, topic in robots:
            base = f'{frame}base_link'
            pub = qos.publisher(node, String, f'{topic}robot_description', 'robot_description')
            pub.publish(String(data=description.urdf(frame, params)))
            self.description_pubs.append(pub)
            frames.append((f'{frame}odom', base))
            frames += [(base, f'{frame}{w}_link') for w in description.WHEEL_NAMES]
            for link in description.sensor_links(params):
                static.transforms.append(transform_stamped(base, f'{frame}{link.name}', stamp.sec,
                                                           stamp.nanosec, link.transform))
        self.static_pub.publish(static)
        self.writer = TransformsWriter(frames)
        self._listened = False
        self._checked = -float('inf')

    def publish(self, sec: int, nanosec: int, poses: Sequence[Pose2D],
                wheel_angles: Sequence[Sequence[float]]) -> None:
        """One TFMessage stamped (sec, nanosec): robot k's odometry pose ``poses[k]`` (odom frame)
        and wheel angles ``wheel_angles[k]`` [rad] (the data of that stamp)."""
        now = time.monotonic()
        if now - self._checked >= LISTENER_CHECK_S:
            self._checked = now
            self._listened = self.tf_pub.get_subscription_count() > 0
        if not self._listened:
            return
        p = self.params

        def transforms():
            for pose, angles in zip(poses, wheel_angles):
                yield description.planar_transform(pose.x, pose.y, pose.theta)
                for i in range(3):
                    yield description.wheel_transform(i, float(angles[i]), p)
        self.tf_pub.publish(self.writer.serialize(((sec, nanosec),), transforms()))
