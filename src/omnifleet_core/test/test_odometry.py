"""Odometry from cumulative counts: wrap-safe deltas, exact arcs, agreement with the ideal plant."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifleet_core.geometry import Pose2D, integrate_body_displacement, wrap_angle
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.odometry import (MAX_SEED_JUMP_M, WheelOdometry, check_odometry_seed,
                                    wrap_count_delta)
from omnifleet_core.robot import RobotParams
from omnifleet_core.sim import Plant

P = RobotParams()
ONE_COUNT_M = 2 * math.pi * P.wheel_radius_m / P.counts_per_rev   # rim travel of one count: 46 um


@given(st.integers(0, 65535), st.integers(-32767, 32767))
def test_wrap_count_delta_recovers_any_change_below_half_range(previous, change):
    current = (previous + change) % 65536
    assert wrap_count_delta(current, previous) == change


def test_wrap_delta_across_the_int16_boundary():
    assert wrap_count_delta(-32768 + 5, 32767 - 4) == 10
    assert wrap_count_delta(3, 65533) == 6


def test_integration_is_an_exact_arc():
    # Constant twist v = 0.2 m/s forward, w = 0.5 rad/s for 2 s: a circle of radius 0.4 m.
    pose = Pose2D()
    steps = 4
    for _ in range(steps):
        pose = integrate_body_displacement(pose, 0.2 * 2 / steps, 0.0, 0.5 * 2 / steps)
    radius, angle = 0.4, 1.0
    assert pose.x == pytest.approx(radius * math.sin(angle), abs=1e-12)
    assert pose.y == pytest.approx(radius * (1 - math.cos(angle)), abs=1e-12)
    assert pose.theta == pytest.approx(angle)


def run_ideal(twist, duration_s, period_s=0.05):
    plant = Plant(profile='ideal')
    odo = WheelOdometry(P)
    odo.update(plant.encoder_counts())
    plant.command(inverse_kinematics(*twist, P))
    t = 0.0
    while t < duration_s - 1e-9:
        plant.step(period_s)
        odo.update(plant.encoder_counts(), period_s)
        t += period_s
    return plant, odo


@pytest.mark.parametrize('twist, duration', [
    ((0.2, 0.0, 0.0), 10.0),            # straight line, 2 m
    ((0.0, 0.0, 1.5), 8.0),             # pure rotation, almost two turns
    ((0.15, 0.05, 0.4), 16.0),          # circle-like arc while translating sideways
    ((0.1 * math.cos(1), 0.1 * math.sin(1), -0.3), 12.0),
])
def test_odometry_reproduces_ideal_motion_within_one_count(twist, duration):
    plant, odo = run_ideal(twist, duration)
    truth = plant.true_pose()
    assert odo.pose.distance_to(truth) <= ONE_COUNT_M
    assert abs(wrap_angle(odo.pose.theta - truth.theta)) <= ONE_COUNT_M / P.wheel_base_m


def test_straight_line_and_circle_geometry():
    plant, odo = run_ideal((0.2, 0.0, 0.0), 10.0)
    assert odo.pose.x == pytest.approx(2.0, abs=ONE_COUNT_M)
    assert odo.pose.y == pytest.approx(0.0, abs=ONE_COUNT_M)
    # Full circle of radius v / w: back at the start.
    v, w = 0.2, 0.5
    plant, odo = run_ideal((v, 0.0, w), 2 * math.pi / w, period_s=2 * math.pi / w / 250)
    assert odo.pose.distance_to(Pose2D()) <= 3 * ONE_COUNT_M
    assert odo.distance_m == pytest.approx(v * 2 * math.pi / w, rel=1e-6)


def test_integer_counts_with_int16_wrap_give_the_same_pose():
    plant = Plant(profile='realistic', seed=3)
    odo_full, odo_wrapped = WheelOdometry(P), WheelOdometry(P)
    plant.command(inverse_kinematics(0.25, 0.0, 0.0, P))
    for _ in range(400):
        plant.step(0.05)
        counts = plant.encoder_counts()
        odo_full.update(counts)
        odo_wrapped.update([(int(c) + 32768) % 65536 - 32768 for c in counts])
    assert abs(int(plant.encoder_counts()[0])) > 65536   # the counters really wrapped
    assert odo_full.pose == odo_wrapped.pose


def test_reset_rebaselines():
    odo = WheelOdometry(P)
    odo.update([0, 0, 0])
    odo.reset(Pose2D(1.0, 2.0, 0.5))
    odo.update([5000, 5000, 5000])       # first update after reset: baseline only
    assert odo.pose == Pose2D(1.0, 2.0, 0.5)
    with pytest.raises(ValueError, match='3 encoder counts'):
        odo.update([1, 2])


def test_a_reseed_keeps_the_counts_baseline_so_the_motion_after_it_goes_on_from_the_seed():
    plant = Plant(profile='ideal')
    odo, reference = WheelOdometry(P), WheelOdometry(P)
    for o in (odo, reference):
        o.update(plant.encoder_counts())
    plant.command(inverse_kinematics(0.1, 0.0, 0.2, P))
    for k in range(40):                      # 2 s; re-seeded halfway, between two updates
        plant.step(0.05)
        if k == 20:
            drifted = odo.pose
            seed = Pose2D(drifted.x + 0.12, drifted.y - 0.05, drifted.theta + 0.1)
            assert odo.reseed(seed) == drifted
            assert odo.pose == seed
            at_seed = reference.pose
        for o in (odo, reference):
            o.update(plant.encoder_counts(), 0.05)
    # The motion after the re-seed (its last 19 updates and the one it came before) is the
    # reference's motion over the same counts, composed on the seed: nothing lost, nothing added.
    moved = reference.pose.relative_to(at_seed)
    expected = seed.compose(moved)
    assert odo.pose.x == pytest.approx(expected.x, abs=1e-9)
    assert odo.pose.y == pytest.approx(expected.y, abs=1e-9)
    assert odo.pose.theta == pytest.approx(expected.theta, abs=1e-9)
    assert odo.distance_m == pytest.approx(reference.distance_m)


Q0 = (0.0, 0.0, 0.0, 1.0)             # yaw 0


@pytest.mark.parametrize('position, quaternion, frame, why', [
    ((math.nan, 2.0), Q0, 'robot1/odom', 'not a finite pose'),
    ((1.0, math.inf), Q0, 'robot1/odom', 'not a finite pose'),
    ((1.0, 2.0), (0.0, 0.0, math.nan, 1.0), 'robot1/odom', 'not a finite pose'),
    ((1e308, 2.0), Q0, 'robot1/odom', 'a re-seed corrects drift'),
    ((1.0 + MAX_SEED_JUMP_M * 1.01, 2.0), Q0, 'robot1/odom', 'a re-seed corrects drift'),
    ((1.0, 2.0), Q0, 'robot2/odom', "is not this odometry's frame 'robot1/odom'"),
    ((1.0, 2.0), Q0, 'map', "is not this odometry's frame"),
    ((1.0, 2.0), (0.0, 0.0, 0.0, 0.0), 'robot1/odom', 'not a unit quaternion'),
    ((1.0, 2.0), (0.0, 0.0, 0.0, 2.0), 'robot1/odom', 'not a unit quaternion'),
    ((1.0, 2.0), (math.sin(0.1), 0.0, 0.0, math.cos(0.1)), 'robot1/odom', 'not a rotation about z'),
])
def test_a_malformed_reseed_is_refused_with_its_reason(position, quaternion, frame, why):
    reason = check_odometry_seed(position, quaternion, frame, 'robot1/odom', Pose2D(1.0, 2.0, 0.0))
    assert reason is not None and why in reason, reason


def test_a_reseed_within_the_drift_bound_is_taken_but_not_before_any_odometry():
    q = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    assert check_odometry_seed((1.1, 1.9), q, 'robot1/odom', 'robot1/odom', Pose2D(1.0, 2.0, 0.0)) is None
    assert check_odometry_seed((1.0 + 0.99 * MAX_SEED_JUMP_M, 2.0), q, 'robot1/odom', 'robot1/odom',
                               Pose2D(1.0, 2.0, 0.0)) is None
    assert 'no odometry yet' in check_odometry_seed((1.0, 2.0), q, 'robot1/odom', 'robot1/odom', None)


def test_forward_speed_sign_convention():
    plant, odo = run_ideal((0.1, 0.0, 0.0), 1.0)
    assert odo.pose.x > 0.09 and abs(odo.pose.y) < 1e-6
    plant, odo = run_ideal((0.0, 0.1, 0.0), 1.0)
    assert odo.pose.y > 0.09 and abs(odo.pose.x) < 1e-6
    assert np.all(np.isfinite([odo.pose.x, odo.pose.y, odo.pose.theta]))


def test_encoder_variances_grow_with_the_distance_travelled():
    from omnifleet_core.odometry import encoder_variances
    assert encoder_variances(0.0) == pytest.approx((1e-6, 1e-6))
    var_xy, var_yaw = encoder_variances(10.0)
    assert math.sqrt(var_xy) == pytest.approx(0.101)        # 1 % of 10 m, on top of 1 mm
    assert math.degrees(math.sqrt(var_yaw)) == pytest.approx(28.7, abs=0.1)   # ~3 deg per metre
    assert encoder_variances(-1.0) == encoder_variances(0.0)
