"""The latched pair's heading from robot_a's gyro (docking/gyro.py) and the pair odometry that uses it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from omnifleet_core.docking import (CoupledBody, DockGeometry, DockMode, GyroBias, GyroConfig,
                                    PairOdometry, Standstill)
from omnifleet_core.docking.offline import run_coupled_path
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.robot import DEFAULT_ROBOT

DEG = math.pi / 180


def test_the_bias_is_learned_while_standing_and_held_while_moving():
    config = GyroConfig()
    rng = np.random.default_rng(3)
    bias, dt = 0.004, 0.02                          # 0.23 deg/s, within the +-0.5 deg/s turn-on
    g = GyroBias(config)
    for _ in range(int(20 / dt)):                   # 20 s standing: true rate 0
        white = config.noise_density_rad_s_sqrt_hz / math.sqrt(dt) * rng.normal()
        assert g.rotation(bias + white, dt, standing=True) == 0.0
    assert g.standing_s == pytest.approx(20.0)
    assert abs(g.bias_rad_s - bias) < 3 * g.sigma_rad_s
    assert g.sigma_rad_s < 1e-4 < config.bias_sigma_rad_s
    learned, sigma = g.bias_rad_s, g.sigma_rad_s
    # Moving: the rotation is the measured one less the bias; the bias is held, its sigma grows.
    assert g.rotation(0.1 + bias, dt, standing=False) == pytest.approx((0.1 + bias - learned) * dt)
    assert g.bias_rad_s == learned and g.sigma_rad_s > sigma
    # A silent gyro's gap, a non-finite rate: nothing integrated, nothing learned.
    assert g.rotation(0.1, 1.0, standing=False) == 0.0
    assert g.rotation(math.nan, dt, standing=True) == 0.0 and g.bias_rad_s == learned
    # The model's heading error grows with the carry's duration, as T^1.5 once the walk dominates.
    assert 0 < g.heading_sigma_rad(10.0) < g.heading_sigma_rad(40.0) < 8 * g.heading_sigma_rad(10.0)
    with pytest.raises(ValueError, match='bias_random_walk'):
        GyroConfig(bias_random_walk_rad_s_sqrt_s=0.0)


def test_standing_needs_the_wheels_still_for_the_hold_time():
    s = Standstill(hold_s=0.5)
    assert not s.update(0.0, [1.0, 2.0, 3.0])
    assert not s.update(0.3, [1.0, 2.0, 3.0])
    assert s.update(0.5, [1.0, 2.0, 3.0])
    assert not s.update(0.6, [1.0, 2.0, 3.001])      # one count moved: not standing again
    assert not s.update(1.0, [1.0, 2.0, 3.001])
    assert s.update(1.1, [1.0, 2.0, 3.001])


def test_pair_odometry_takes_the_gyros_rotation_and_fits_only_the_translation():
    body = CoupledBody.docked(DockGeometry(DockMode.LATERAL))
    twist = (0.2, 0.05, 0.0)                          # a pure translation of the pair
    wa, wb = (inverse_kinematics(*t, DEFAULT_ROBOT) for t in body.member_twists(twist))
    wheels = PairOdometry(body, Pose2D(), [0.0] * 3, [0.0] * 3, in_radians=True)
    gyro = PairOdometry(body, Pose2D(), [0.0] * 3, [0.0] * 3, in_radians=True)
    pw = wheels.update(wa * 1.0, wb * 1.0)
    pg = gyro.update(wa * 1.0, wb * 1.0, rotation_rad=0.01)   # the gyro saw the pair turn
    assert (pw.x, pw.y, pw.theta) == pytest.approx((0.2, 0.05, 0.0), abs=1e-9)
    assert pg.theta == pytest.approx(0.01)
    assert math.hypot(pg.x, pg.y) == pytest.approx(math.hypot(0.2, 0.05), rel=1e-3)


def test_an_8_m_carry_on_odometry_holds_its_heading_with_the_gyro_where_the_wheels_drift():
    """Seed 1 of bench/pair_carry.py forward: the true body 0.1 deg off the estimated one, noise
    realistic. The six wheels alone end 5.9 deg off on ground truth; with the gyro the error is
    within the 3-sigma bound of the bias model over the carry."""
    path = [Pose2D(), Pose2D(8.0, 0.0, 0.0)]
    error = Pose2D(0.0, 0.0, -0.1 * DEG)
    wheels = run_coupled_path(path, DockMode.LATERAL, 'realistic', 1, body_error=error)
    gyro = run_coupled_path(path, DockMode.LATERAL, 'realistic', 1, body_error=error, gyro=True,
                            standstill_s=20.0)
    assert wheels.reached and gyro.reached
    assert abs(wheels.estimate.theta) < 0.2 * DEG      # the wheels do not see their own turn
    assert abs(wheels.truth.theta) > 3 * DEG
    model = GyroBias()
    model.variance = gyro.gyro_bias_sigma_rad_s ** 2
    bound = 3 * model.heading_sigma_rad(gyro.duration_s)
    assert abs(gyro.truth.theta) < min(bound, abs(wheels.truth.theta) / 3)
    assert math.hypot(gyro.truth.x - 8.0, gyro.truth.y) < 0.15
