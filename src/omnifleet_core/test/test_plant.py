"""The plant simulator: ideal exactness, the realistic profile's statistics, determinism."""
import math

import numpy as np
import pytest

from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.robot import RobotParams
from omnifleet_core.sim import FleetPlant, Plant, load_noise_profile, noise_profile_names

P = RobotParams()


def test_profiles_exist_and_unknown_names_are_errors():
    assert {'ideal', 'realistic'} <= set(noise_profile_names())
    with pytest.raises(ValueError, match="unknown noise profile 'bumpy'"):
        load_noise_profile('bumpy')


def test_realistic_profile_has_the_survey_figures():
    p = load_noise_profile('realistic')
    assert (p.motor_time_constant_s, p.pwm_dead_zone, p.motor_gain_error, p.wheel_radius_error,
            p.slip_sigma, p.encoder_quantization) == (0.070, 0.10, 0.05, 0.01, 0.015, True)


def test_ideal_plant_follows_commands_exactly():
    plant = Plant(Pose2D(1.0, 2.0, 0.3), profile='ideal')
    plant.command(inverse_kinematics(0.2, 0.0, 0.0, P))
    plant.step(1.0)
    pose = plant.true_pose()
    assert pose.x == pytest.approx(1.0 + 0.2 * math.cos(0.3), abs=1e-12)
    assert pose.y == pytest.approx(2.0 + 0.2 * math.sin(0.3), abs=1e-12)
    assert pose.theta == pytest.approx(0.3, abs=1e-12)
    counts = plant.encoder_counts()
    assert counts.dtype == float      # no quantization in the ideal profile
    assert counts[0] == pytest.approx(0.2 / P.wheel_radius_m / (2 * math.pi) * 3960)


def test_motor_lag_is_first_order_with_70ms():
    plant = Plant(profile='realistic', seed=0)
    gain = plant.fleet.motor_gain[0, 0]
    cmd = 8.0
    plant.command([cmd, 0.0, 0.0])
    plant.step(0.070)
    duty = cmd / P.no_load_speed_rad_s
    steady = gain * P.no_load_speed_rad_s * (duty - 0.1) / 0.9
    assert plant.wheel_speeds[0] == pytest.approx(steady * (1 - math.exp(-1)), rel=1e-9)
    plant.step(1.0)
    assert plant.wheel_speeds[0] == pytest.approx(steady, rel=1e-6)


def test_dead_zone_stops_small_commands():
    plant = Plant(profile='realistic', seed=0)
    plant.command([0.09 * P.no_load_speed_rad_s, -0.05 * P.no_load_speed_rad_s, 0.0])
    plant.step(0.5)
    assert np.all(plant.wheel_speeds == 0.0)
    assert np.all(plant.encoder_counts() == 0)


def test_fixed_errors_within_their_bounds_and_spread():
    fleet = FleetPlant([Pose2D()] * 2000, profile='realistic', seed=7)
    gains = fleet.motor_gain.ravel()
    radii = fleet.wheel_radius_m.ravel() / P.wheel_radius_m - 1
    assert np.all(np.abs(gains - 1) <= 0.05) and np.all(np.abs(radii) <= 0.01)
    # Uniform on [-a, a]: standard deviation a / sqrt(3).
    assert np.std(gains) == pytest.approx(0.05 / math.sqrt(3), rel=0.05)
    assert np.std(radii) == pytest.approx(0.01 / math.sqrt(3), rel=0.05)


def test_slip_spread_matches_sigma():
    # Pure rotation of many robots: the heading reached after 1000 steps of 1 ms spreads by the
    # slip of 3000 independent wheel displacements: std(theta) = theta * sigma / sqrt(3000).
    n = 4000
    fleet = FleetPlant([Pose2D()] * n, profile='realistic', seed=11)
    fleet.motor_gain[:] = 1.0
    fleet.wheel_radius_m[:] = P.wheel_radius_m
    fleet.wheel_speed[:] = 5.0          # start at speed: no lag transient
    # The command whose steady state, through the 10 % dead zone, is exactly 5 rad/s.
    fleet.commanded[:] = (5.0 / P.no_load_speed_rad_s * 0.9 + 0.1) * P.no_load_speed_rad_s
    fleet.step(1.0)
    expected_theta = 5.0 * P.wheel_radius_m / P.wheel_base_m * 1.0
    theta = np.unwrap(fleet.theta)
    assert np.mean(theta) == pytest.approx(wrap(expected_theta), abs=1e-3)
    assert np.std(theta) == pytest.approx(expected_theta * 0.015 / math.sqrt(3000), rel=0.06)


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_same_seed_same_robot_other_seed_other_robot():
    def run(seed):
        plant = Plant(profile='realistic', seed=seed)
        plant.command(inverse_kinematics(0.2, 0.05, 0.3, P))
        plant.step(2.0)
        return plant.true_pose(), tuple(plant.encoder_counts())
    assert run(5) == run(5)
    assert run(5) != run(6)


def test_stepping_in_pieces_equals_stepping_at_once():
    a, b = Plant(profile='ideal'), Plant(profile='ideal')
    for plant in (a, b):
        plant.command(inverse_kinematics(0.1, 0.1, 0.7, P))
    a.step(0.5)
    for _ in range(50):
        b.step(0.01)
    assert a.true_pose().distance_to(b.true_pose()) < 1e-12


def test_speed_scale_slows_a_robot():
    fleet = FleetPlant([Pose2D(), Pose2D()], profile='ideal')
    fleet.speed_scale[1] = 0.5
    for i in range(2):
        fleet.command(i, inverse_kinematics(0.2, 0.0, 0.0, P))
    fleet.step(1.0)
    assert fleet.true_pose(0).x == pytest.approx(0.2)
    assert fleet.true_pose(1).x == pytest.approx(0.1)


def test_bad_commands_are_rejected():
    plant = Plant()
    with pytest.raises(ValueError, match='3 finite numbers'):
        plant.command([1.0, float('nan'), 0.0])
