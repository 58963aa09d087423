"""The newest pose of a robot from a nav_msgs/Odometry topic, without per-message Python work.

A node that follows many robots' 50 Hz odometry but acts on it at its own, lower rate (a 20 Hz
control loop, a 10 Hz fleet supervisor) subscribes with ``raw=True``: each message then costs only
the copy of its serialized bytes (:meth:`PoseInbox.on_raw`), and the pose is decoded when it is read
(:attr:`PoseInbox.pose`), at most once per message. Measured here (bench notes in node_runner):
deserializing an Odometry in rclpy costs about 100 us of CPU; :func:`odometry_pose_from_cdr` reads the
stamp and planar pose straight from the CDR bytes in a few microseconds and falls back to rclpy's
deserializer for an encoding it does not know.

The subscription keeps the contract: the same topic, type and QoS as a deserializing subscriber.

Polled (:class:`PolledSubscription`): a node that acts on a stream at its own rate need not be
woken for each message at all. Its subscription is then served by no executor; the inbox that
follows it (:meth:`~PoseInbox.follow`) takes what arrived when it is read (at most every
POLL_GRAIN_S), each message with its arrival time as the middleware recorded it, so that liveness and staleness
are judged as with a callback per message. A reader of the newest only keeps a queue of depth 1:
one take per read instead of one executor event per message (the fleet planner and the task
dispatcher follow every robot's 50 Hz odometry at 10 and 5 Hz).
"""
from __future__ import annotations

import math
import struct
import time

from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message

from omnifleet_core.geometry import Pose2D
from omnifleet_ros import cdr
from omnifleet_ros.cdr import U32 as _U32, read_header

POLL_GRAIN_S = 0.002       # a polled inbox takes its new messages at most this often [s]
_POSE = struct.Struct('<7d')        # position x, y, z; orientation x, y, z, w


def _yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _odometry_pose(body, align8: int) -> tuple[float, Pose2D]:
    t, offset = read_header(body)
    offset += -offset % 4
    offset += 4 + _U32.unpack_from(body, offset)[0]           # child_frame_id
    offset += -offset % align8
    x, y, _z, qx, qy, qz, qw = _POSE.unpack_from(body, offset)
    return t, Pose2D(x, y, _yaw(qx, qy, qz, qw))


def _message_pose(msg: Odometry) -> tuple[float, Pose2D]:
    p = msg.pose.pose
    return (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
            Pose2D(p.position.x, p.position.y, _yaw(p.orientation.x, p.orientation.y,
                                                    p.orientation.z, p.orientation.w)))


def odometry_pose_from_cdr(data: bytes) -> tuple[float, Pose2D]:
    """(header stamp [s], planar pose) of a serialized nav_msgs/Odometry (its frames' own)."""
    return cdr.read(data, Odometry, _odometry_pose, _message_pose)


def _never(_data) -> None:
    raise AssertionError('a polled subscription is served by no executor')


class PolledSubscription:
    """A ``raw=True`` subscription (made by ``node.create_subscription`` with the given arguments:
    topic, type, QoS and its overrides as any other) that no executor serves: :meth:`take` takes its
    messages when the owner wants them."""

    def __init__(self, node, msg_type, name: str, qos_profile, **kwargs):
        self._type = msg_type
        self._sub = node.create_subscription(msg_type, name, _never, qos_profile, raw=True, **kwargs)
        # rclpy's executors (both kinds) serve the subscriptions in node.subscriptions: out of it
        # before the executor's next look at the node (this runs in its thread), this one is
        # served by none.
        node._subscriptions.remove(self._sub)

    @property
    def topic_name(self) -> str:
        return self._sub.topic_name

    def take(self) -> list:
        """The messages arrived since the last take, oldest first: (serialized bytes, arrival time
        [s, time.monotonic()] as the middleware stamped it, now where it did not)."""
        taken = []
        with self._sub.handle:
            while (got := self._sub.handle.take_message(self._type, True)) is not None:
                taken.append(got)
        if not taken:
            return taken
        now = time.monotonic()
        offset_ns = time.monotonic_ns() - time.time_ns()
        return [(data, min(now, (info['received_timestamp'] + offset_ns) * 1e-9)
                 if info.get('received_timestamp') else now) for data, info in taken]

    def destroy(self) -> None:
        self._sub.destroy()


class _Inbox:
    """Messages of one topic, from a callback (:meth:`on_raw`) or taken from a followed
    :class:`PolledSubscription` when read (:meth:`poll`)."""

    __slots__ = ('_source', '_polled_s')

    def __init__(self):
        self._source: PolledSubscription | None = None
        self._polled_s = -math.inf

    def follow(self, source: PolledSubscription) -> PolledSubscription:
        """Take the messages of ``source`` whenever this inbox is read; returns ``source``."""
        self._source = source
        return source

    def poll(self) -> None:
        """Take what the followed subscription received (not again within POLL_GRAIN_S)."""
        if self._source is None:
            return
        now = time.monotonic()
        if now - self._polled_s < POLL_GRAIN_S:
            return
        self._polled_s = now
        for data, arrived_s in self._source.take():
            self._store(data, arrived_s)

    def on_raw(self, data: bytes, arrived_s: float | None = None) -> None:
        """A message's bytes (a ``raw=True`` subscription's callback), arrived now or at
        ``arrived_s`` [s, time.monotonic()]."""
        self._store(data, time.monotonic() if arrived_s is None else arrived_s)

    def _store(self, data: bytes, arrived_s: float) -> None:
        raise NotImplementedError


class PoseInbox(_Inbox):
    """The latest Odometry of one topic: its bytes, when it arrived [s, monotonic], and the decoded
    pose on demand. Pass :meth:`on_raw` as the callback of a ``raw=True`` subscription, or
    :meth:`follow` a :class:`PolledSubscription`."""

    __slots__ = ('_raw', '_pose', '_stamp_s', '_received_s', '_count', '_listener')

    def __init__(self, on_message=None):
        """``on_message(arrival_s)``: called with the arrival time of each message (e.g. liveness)."""
        super().__init__()
        self._raw: bytes | None = None
        self._pose: Pose2D | None = None
        self._stamp_s = math.nan
        self._received_s = -math.inf
        self._count = 0
        self._listener = on_message

    def _store(self, data: bytes, arrived_s: float) -> None:
        self._raw = data
        self._pose = None
        self._received_s = arrived_s
        self._count += 1
        if self._listener is not None:
            self._listener(arrived_s)

    def _decode(self) -> None:
        self.poll()
        if self._pose is None and self._raw is not None:
            self._stamp_s, self._pose = odometry_pose_from_cdr(self._raw)

    @property
    def pose(self) -> Pose2D | None:
        """The newest pose (in the message's frame), or None before the first message."""
        self._decode()
        return self._pose

    @property
    def stamp_s(self) -> float:
        """The newest message's header stamp [s]; nan before the first message."""
        self._decode()
        return self._stamp_s

    @property
    def received_s(self) -> float:
        """When the newest message arrived [s, monotonic]; -inf before the first."""
        self.poll()
        return self._received_s

    @property
    def count(self) -> int:
        """Messages received."""
        self.poll()
        return self._count


class MessageInbox:
    """The latest message of one topic, kept serialized and deserialized (by rclpy) when read, at
    most once per message. Pass :meth:`on_raw` as the callback of a ``raw=True`` subscription."""

    __slots__ = ('_type', '_raw', '_msg', 'received_s', 'count')

    def __init__(self, msg_type):
        self._type = msg_type
        self._raw: bytes | None = None
        self._msg = None
        self.received_s = -math.inf
        self.count = 0

    def on_raw(self, data: bytes) -> None:
        self._raw = data
        self._msg = None
        self.received_s = time.monotonic()
        self.count += 1

    @property
    def message(self):
        """The newest message, or None before the first one."""
        if self._msg is None and self._raw is not None:
            self._msg = deserialize_message(self._raw, self._type)
        return self._msg


class OdometryHistory(_Inbox):
    """The last ``size`` Odometry messages of one topic, serialized; iterating it (newest first with
    ``reversed``) yields (header stamp [s], planar pose), decoded as it goes."""

    __slots__ = ('_raw', '_count')

    def __init__(self, size: int):
        from collections import deque
        super().__init__()
        self._raw: deque = deque(maxlen=size)
        self._count = 0

    def _store(self, data: bytes, arrived_s: float) -> None:
        self._raw.append(data)
        self._count += 1

    @property
    def count(self) -> int:
        """Messages received."""
        self.poll()
        return self._count

    def __len__(self) -> int:
        self.poll()
        return len(self._raw)

    def __iter__(self):
        self.poll()
        return (odometry_pose_from_cdr(d) for d in list(self._raw))

    def __reversed__(self):
        self.poll()
        return (odometry_pose_from_cdr(d) for d in reversed(list(self._raw)))

    @property
    def newest_stamp_s(self) -> float:
        """The header stamp of the newest message [s]; nan when it holds nothing."""
        self.poll()
        return odometry_pose_from_cdr(self._raw[-1])[0] if self._raw else math.nan

    def moved_since(self, stamp_s: float) -> Pose2D | None:
        """The odometry's motion from ``stamp_s`` (its newest message stamped at or before then) to
        its newest message, in the robot's frame at ``stamp_s``; None when it does not reach back
        that far (or holds nothing)."""
        newest = None
        for t, pose in reversed(self):
            if newest is None:
                newest = pose
            if t <= stamp_s + 1e-4:
                return newest.relative_to(pose)
        return None
