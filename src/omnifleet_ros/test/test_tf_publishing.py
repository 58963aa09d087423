"""TransformsWriter's bytes decode to the TFMessage rclpy serializes (same length and content), and the map -> odom
correction composed with the odometry gives the fused pose."""
from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from tf2_msgs.msg import TFMessage

from omnifleet_core import description
from omnifleet_core.geometry import Pose2D
from omnifleet_ros.tf_publishing import (TransformsWriter, correction, seconds_to_stamp,
                                         transform_stamped)

value = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
frame = st.text(alphabet='abcdefghijklmnopqrstuvwxyz0123456789_/', min_size=1, max_size=30)
stamp = st.tuples(st.integers(0, 2 ** 31 - 1), st.integers(0, 999_999_999))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(frame, frame, stamp, value, value, value, value), min_size=1, max_size=8),
       st.booleans())
def test_the_bytes_are_rclpys(items, one_stamp):
    frames = [(p, c) for p, c, *_ in items]
    stamps = [s for _, _, s, *_ in items]
    if one_stamp:
        stamps = stamps[:1]
    transforms = [(x, y, z, *description.quaternion_from_rpy(0.1, -0.2, yaw))
                  for _, _, _, x, y, yaw, z in items]
    writer = TransformsWriter(frames)
    data = writer.serialize(stamps, transforms)
    reference = TFMessage(transforms=[
        transform_stamped(p, c, *(stamps[0] if one_stamp else stamps[k]), transforms[k])
        for k, (p, c) in enumerate(frames)])
    expected = serialize_message(reference)
    # Byte for byte but for the CDR padding, which carries no data (rclpy leaves it as it finds it).
    assert len(data) == len(expected)
    back = deserialize_message(data, TFMessage)
    assert back == deserialize_message(expected, TFMessage) == reference
    assert [t.child_frame_id for t in back.transforms] == [c for _, c in frames]
    # The template is reused: a second message with other values is right too.
    again = writer.serialize(stamps, [(1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)] * len(frames))
    assert deserialize_message(again, TFMessage).transforms[-1].transform.translation.y == 2.0


@settings(max_examples=200, deadline=None)
@given(value, value, st.floats(-math.pi, math.pi), value, value, st.floats(-math.pi, math.pi))
def test_correction_composed_with_odometry_is_the_fused_pose(fx, fy, fth, ox, oy, oth):
    fused, odom = Pose2D(fx, fy, fth), Pose2D(ox, oy, oth)
    back = correction(fused, odom).compose(odom)
    assert math.hypot(back.x - fx, back.y - fy) < 1e-9 * (1 + abs(fx) + abs(fy) + abs(ox) + abs(oy))
    assert abs(math.remainder(back.theta - fth, 2 * math.pi)) < 1e-9


def test_seconds_to_stamp_never_yields_a_full_second_of_nanoseconds():
    assert seconds_to_stamp(12.9999999999) == (13, 0)
    assert seconds_to_stamp(1.5) == (1, 500_000_000)
