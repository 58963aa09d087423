"""The fleet's 50 Hz sensor messages read from, and written to, their serialized (CDR) bytes.

A node that takes many robots' streams pays for each message rclpy deserializes (a Python message
object built field by field: about 100 us for a JointState or an Imu here) and for each it serializes
from a message object (about 20 us more than publishing ready bytes; bench notes in docs/scaling.md).
The localization takes every wheel_states and imu message of its robots, the bridge every cmd_vel,
and the bridge publishes wheel_states and imu per robot per step, so these are read and written here
straight from and into the bytes:

* readers (:func:`joint_positions_from_cdr`, :func:`imu_yaw_rate_from_cdr`, :func:`twist_from_cdr`):
  the few fields the node uses, for little-endian CDR (XCDR1, what Fast DDS sends, and XCDR2);
  anything else (another encapsulation, a truncated message) goes through rclpy's deserializer,
  which then says what is wrong with it;
* :class:`CdrTemplate`: a message serialized once by rclpy with unique marker values in its varying
  fields; each message is then a copy of those bytes with the stamp and the values packed in at the
  markers' offsets. The bytes are those rclpy publishes for the same message (test_cdr.py decodes
  them with rclpy and with the bag reader, rosbags).

Subscriptions and publishers keep their topics, types and QoS (``raw=True`` on the reader's side).
"""
from __future__ import annotations

import struct
from typing import Sequence

from geometry_msgs.msg import Twist
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState

# RTPS encapsulation identifiers (first two bytes, big-endian) of little-endian plain CDR, and the
# largest alignment of a double in each: classic CDR (XCDR1) aligns 8-byte types to 8, XCDR2 to 4.
_MAX_ALIGN = {0x0001: 8, 0x0007: 4}
_STAMP = struct.Struct('<iI')
U32 = struct.Struct('<I')
_D = struct.Struct('<d')
_D3 = struct.Struct('<3d')
_TWIST = struct.Struct('<6d')
# The stamp a template is serialized with (found again by its bytes).
MARK_SEC, MARK_NANOSEC = 1_234_567_891, 987_654_321


def marker(k: int) -> float:
    """The k-th marker value (k < 90): distinct doubles no real field holds."""
    return (k + 1) * 1.0e-301


def cdr_body(data) -> tuple[memoryview, int] | None:
    """(the bytes after the 4-byte encapsulation header, alignment of a double) or None."""
    if len(data) < 4:
        return None
    align8 = _MAX_ALIGN.get(int.from_bytes(data[:2], 'big'))
    return None if align8 is None else (memoryview(data)[4:], align8)


def read_header(body) -> tuple[float, int]:
    """(stamp [s], offset after frame_id) of a std_msgs/Header at the start of ``body``."""
    sec, nanosec = _STAMP.unpack_from(body, 0)
    return sec + nanosec * 1e-9, 8 + 4 + U32.unpack_from(body, 8)[0]


def _align(offset: int, n: int) -> int:
    return offset + (-offset % n)


def read(data: bytes, msg_type, fast, slow):
    """``fast(body, align8)`` on little-endian CDR bytes (:func:`cdr_body`); ``slow(message)`` on
    rclpy's deserialization for any other encoding or a message ``fast`` finds truncated
    (struct.error), so that rclpy says what is wrong with it."""
    found = cdr_body(data)
    if found is not None:
        try:
            return fast(*found)
        except struct.error:
            pass
    return slow(deserialize_message(bytes(data), msg_type))


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _joint_positions(body, align8: int) -> tuple[float, tuple[float, ...]]:
    t, offset = read_header(body)
    offset = _align(offset, 4)
    names = U32.unpack_from(body, offset)[0]
    offset += 4
    for _ in range(names):
        offset = _align(offset, 4)
        offset += 4 + U32.unpack_from(body, offset)[0]
    offset = _align(offset, 4)
    count = U32.unpack_from(body, offset)[0]
    offset = _align(offset + 4, align8) if count else offset + 4
    return t, struct.unpack_from(f'<{count}d', body, offset)


def joint_positions_from_cdr(data: bytes) -> tuple[float, tuple[float, ...]]:
    """(header stamp [s], positions) of a serialized sensor_msgs/JointState."""
    return read(data, JointState, _joint_positions,
                lambda msg: (_stamp_s(msg), tuple(float(a) for a in msg.position)))


def _imu_yaw_rate(body, align8: int) -> tuple[float, float]:
    t, offset = read_header(body)
    # orientation (4 doubles), its covariance (9), then angular_velocity (x, y, z).
    return t, _D3.unpack_from(body, _align(offset, align8) + 8 * 13)[2]


def imu_yaw_rate_from_cdr(data: bytes) -> tuple[float, float]:
    """(header stamp [s], angular_velocity.z [rad/s]) of a serialized sensor_msgs/Imu."""
    return read(data, Imu, _imu_yaw_rate, lambda msg: (_stamp_s(msg), msg.angular_velocity.z))


def _twist(body, _align8: int) -> tuple[float, float, float]:
    lx, ly, _lz, _ax, _ay, az = _TWIST.unpack_from(body, 0)
    return lx, ly, az


def twist_from_cdr(data: bytes) -> tuple[float, float, float]:
    """(linear.x, linear.y, angular.z) of a serialized geometry_msgs/Twist."""
    return read(data, Twist, _twist, lambda msg: (msg.linear.x, msg.linear.y, msg.angular.z))


def _decodes_to(data: bytes, msg) -> bool:
    try:
        return deserialize_message(data, type(msg)) == msg
    except Exception:  # noqa: BLE001 - rclpy raises a plain exception for a truncated message
        return False


class CdrTemplate:
    """Serialized messages of one type in which only the header stamp and some doubles change.

    ``msg`` holds ``marker(0) .. marker(n - 1)`` in the fields that change, in the order
    :meth:`serialize` takes their values, and (``stamped``) the stamp (MARK_SEC, MARK_NANOSEC)."""

    def __init__(self, msg, n_values: int, stamped: bool = True):
        data = serialize_message(msg)
        # rclpy's serializer pads the end after an empty sequence of doubles (a JointState's effort)
        # to 8 bytes, which its publish path does not, and a bag reader (rosbags: the demo's report)
        # refuses the longer message: the template is the shortest prefix that is the same message.
        while len(data) > 8 and _decodes_to(data[:len(data) - 4], msg):
            data = data[:len(data) - 4]
        offsets = []
        for k in range(n_values):
            packed = _D.pack(marker(k))
            at = data.find(packed)
            if at < 0 or data.find(packed, at + 1) >= 0:
                raise RuntimeError(f'{type(msg).__name__} serialization: value {k} not found '
                                   f'exactly once')
            offsets.append(at)
        self._stamp_at = None
        if stamped:
            self._stamp_at = data.find(_STAMP.pack(MARK_SEC, MARK_NANOSEC))
            if self._stamp_at < 0:
                raise RuntimeError(f'{type(msg).__name__} serialization: header stamp not found')
        # Runs of values that lie next to each other in the bytes, each packed by one struct.
        self._runs: list[tuple[int, int, int, struct.Struct]] = []
        k = 0
        while k < n_values:
            j = k + 1
            while j < n_values and offsets[j] == offsets[j - 1] + 8:
                j += 1
            self._runs.append((offsets[k], k, j, struct.Struct(f'<{j - k}d')))
            k = j
        self._template = bytearray(data)

    def serialize(self, sec: int, nanosec: int, values: Sequence[float]) -> bytes:
        """The message stamped (sec, nanosec) with the fields' ``values`` (floats, in order)."""
        buf = self._template
        if self._stamp_at is not None:
            _STAMP.pack_into(buf, self._stamp_at, sec, nanosec)
        for at, k, j, packer in self._runs:
            packer.pack_into(buf, at, *values[k:j])
        return bytes(buf)
