"""Kinematics: eq. (5.2) known vectors, its exact inverse, saturation that keeps direction."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifleet_core.kinematics import (forward_kinematics, inverse_kinematics, saturate_twist,
                                       saturate_wheel_speeds, wheel_matrix)
from omnifleet_core.robot import RobotParams

P = RobotParams()
R, L = 0.029, 0.10


def test_constants_match_the_report():
    assert P.wheel_radius_m == R and P.wheel_base_m == L
    assert P.counts_per_rev == 3960
    assert P.max_wheel_speed_rad_s == pytest.approx(0.85 * 110 * 2 * math.pi / 60)
    assert P.max_wheel_speed_rad_s == pytest.approx(9.7913, abs=1e-4)


@pytest.mark.parametrize('twist, wheels', [
    ((0.1, 0.0, 0.0), (0.1 / R, -0.05 / R, -0.05 / R)),
    ((0.0, 0.1, 0.0), (0.0, 0.1 * math.sqrt(3) / 2 / R, -0.1 * math.sqrt(3) / 2 / R)),
    ((0.0, 0.0, 1.0), (L / R, L / R, L / R)),
    ((0.2, -0.1, 0.5), ((0.2 + 0.05) / R,
                        (-0.1 - 0.1 * math.sqrt(3) / 2 + 0.05) / R,
                        (-0.1 + 0.1 * math.sqrt(3) / 2 + 0.05) / R)),
])
def test_inverse_kinematics_known_vectors(twist, wheels):
    np.testing.assert_allclose(inverse_kinematics(*twist, P), wheels, rtol=1e-12, atol=1e-12)


def test_inverse_kinematics_is_the_report_matrix():
    twist = np.array([0.13, -0.07, 0.9])
    np.testing.assert_allclose(inverse_kinematics(*twist, P), wheel_matrix(L) @ twist / R)


finite = st.floats(-1.0, 1.0, allow_nan=False)


@given(finite, finite, st.floats(-5.0, 5.0, allow_nan=False),
       st.floats(0.05, 0.3), st.floats(0.01, 0.05))
@settings(max_examples=200, deadline=None)
def test_forward_inverts_inverse(vx, vy, wz, base, radius):
    params = RobotParams(wheel_radius_m=radius, wheel_base_m=base)
    back = forward_kinematics(inverse_kinematics(vx, vy, wz, params), params)
    np.testing.assert_allclose(back, (vx, vy, wz), atol=1e-12)


@given(st.lists(st.floats(-60, 60, allow_nan=False), min_size=3, max_size=3))
@settings(max_examples=200, deadline=None)
def test_saturation_keeps_direction_and_limit(wheels):
    out = saturate_wheel_speeds(wheels, params=P)
    w = np.asarray(wheels)
    assert np.max(np.abs(out)) <= P.max_wheel_speed_rad_s + 1e-9
    if np.max(np.abs(w)) <= P.max_wheel_speed_rad_s:
        np.testing.assert_allclose(out, w)
        return
    # One common factor: the body twist keeps its direction and its v/omega ratio.
    t_in = np.array(forward_kinematics(w, P))
    t_out = np.array(forward_kinematics(out, P))
    k = np.dot(t_out, t_in) / np.dot(t_in, t_in)
    assert 0 < k < 1
    np.testing.assert_allclose(t_out, k * t_in, atol=1e-12)


def test_saturate_twist_scales_translation_and_rotation_together():
    (vx, vy, wz), scale = saturate_twist(1.0, 0.5, 3.0, P)
    assert 0 < scale < 1
    assert (vx, vy, wz) == pytest.approx((scale * 1.0, scale * 0.5, scale * 3.0))
    assert np.max(np.abs(inverse_kinematics(vx, vy, wz, P))) == pytest.approx(P.max_wheel_speed_rad_s)


def test_max_linear_speed_is_reachable_in_every_direction():
    v = P.max_linear_speed_m_s
    for heading in np.linspace(0, 2 * math.pi, 73):
        w = inverse_kinematics(v * math.cos(heading), v * math.sin(heading), 0.0, P)
        assert np.max(np.abs(w)) <= P.max_wheel_speed_rad_s + 1e-9


def test_bad_params_are_rejected_by_name():
    with pytest.raises(ValueError, match='wheel_base_m'):
        RobotParams(wheel_base_m=0.0)
    with pytest.raises(ValueError, match='speed_margin'):
        RobotParams(speed_margin=1.5)
