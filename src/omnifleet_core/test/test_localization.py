"""The localization filter on simulated data with known truth (estimation/ekf.py)."""
import math
from dataclasses import replace

import numpy as np
import pytest

from omnifleet_core.estimation import (FiducialSighting, LocalizationFilter, config_for_profile)
from omnifleet_core.estimation.calibration import (SimulatedCalibrationRobot, calibration_pattern,
                                                   run_calibration)
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.sim import Plant, load_noise_profile
from omnifleet_core.sim.sensors import RobotSensors

REALISTIC = load_noise_profile('realistic')


def make(start=Pose2D(), seed=0, profile=REALISTIC):
    plant = Plant(start, profile, seed)
    sensors = RobotSensors(plant)
    filt = LocalizationFilter(start, plant.time_s, config_for_profile(profile),
                              counts=tuple(plant.encoder_counts()))
    return plant, sensors, filt


def drive(plant, sensors, filt, twist, duration_s, tick_s=0.05, skip_fiducials=False, each=None):
    plant.command(inverse_kinematics(*twist))
    for _ in range(int(round(duration_s / tick_s))):
        plant.step(tick_s)
        for m in sensors.take():
            if skip_fiducials and isinstance(m, FiducialSighting):
                continue
            filt.add(m)
        if each:
            each()


def test_gyro_bias_recovered_at_standstill():
    for seed in range(3):
        plant, sensors, filt = make(seed=seed)
        drive(plant, sensors, filt, (0, 0, 0), 3.0)
        sigma = filt.gyro_bias_sigma_rad_s
        assert sigma < 1e-4
        assert abs(filt.gyro_bias_rad_s - sensors.gyro_bias_rad_s) < 3 * sigma
        assert filt.pose.distance_to(plant.true_pose()) < 1e-9


def test_calibration_pattern_recovers_radii_within_0_1_percent_and_the_bias():
    plant = Plant(Pose2D(0.25, 0.25, 0.0), REALISTIC, seed=4)
    sensors = RobotSensors(plant)
    result, filt = run_calibration(SimulatedCalibrationRobot(plant, sensors),
                                   config_for_profile(REALISTIC), calibration_pattern(repeats=1),
                                   start_pose=Pose2D(0.25, 0.25, 0.0))
    true_scale = plant.wheel_radii_m / 0.029
    assert np.max(np.abs(true_scale - 1)) > 0.002          # the robot's radii really are off
    assert np.all(np.abs(np.array(result.radius_scale) / true_scale - 1) < 0.001)
    assert abs(result.gyro_bias_rad_s - sensors.gyro_bias_rad_s) < 3 * result.gyro_bias_sigma_rad_s
    assert filt.pose.distance_to(plant.true_pose()) < 0.002


def test_no_fiducials_for_a_long_stretch_covariance_grows_without_jumps():
    # 30 s of driving on encoders and gyro alone.
    plant, sensors, filt = make(seed=2)
    drive(plant, sensors, filt, (0, 0, 0), 2.0)
    traces, errors = [], []

    def record():
        t = plant.true_pose()
        e = filt.pose
        traces.append(np.trace(filt.pose_covariance[:2, :2]))
        errors.append(np.array([e.x - t.x, e.y - t.y]))
    drive(plant, sensors, filt, (0.15, 0.0, 0.0), 15.0, each=record, skip_fiducials=True)
    drive(plant, sensors, filt, (0.1, 0.1, 0.1), 15.0, each=record, skip_fiducials=True)
    assert filt.stats.fiducials_accepted == 0
    forward = traces[:300]
    assert np.all(np.diff(forward) >= -1e-12)                     # grows while driving on
    assert traces[-1] > 20 * traces[0]
    steps = np.linalg.norm(np.diff(np.array(errors), axis=0), axis=1)
    # No jump between ticks: an estimate moves by a small part of its own uncertainty (it moves most
    # when the first turn reveals the mean wheel scale, which driving straight cannot).

    assert np.all(steps < 0.5 * np.sqrt(np.array(traces[1:])))
    assert np.median(steps) < 1e-4
    sigma = math.sqrt(traces[-1])
    assert np.linalg.norm(errors[-1]) < 3 * sigma                 # honest: error within 3 sigma


def test_outlier_fiducial_rejected_good_one_accepted():
    plant, sensors, filt = make(start=Pose2D(0.25, 0.25, 0.0), seed=1)
    drive(plant, sensors, filt, (0, 0, 0), 1.0, skip_fiducials=True)
    drive(plant, sensors, filt, (0.1, 0.0, 0.0), 3.0, skip_fiducials=True)
    truth = plant.true_pose()
    col, row = math.floor(truth.x / 0.5), math.floor(truth.y / 0.5)
    code = Pose2D((col + 0.5) * 0.5, (row + 0.5) * 0.5, 0.0)
    rel = truth.relative_to(code)
    before = filt.pose
    filt.add(FiducialSighting(filt.t_s, col, row, rel.x + 0.3, rel.y, rel.theta))
    assert filt.stats.fiducials_rejected == 1 and filt.pose == before
    filt.add(FiducialSighting(filt.t_s, col, row + 1, rel.x, rel.y, rel.theta))   # wrong code id
    assert filt.stats.fiducials_rejected == 2
    filt.add(FiducialSighting(filt.t_s, col, row, rel.x, rel.y, rel.theta))
    assert filt.stats.fiducials_accepted == 1
    assert filt.pose.distance_to(truth) < 0.5 * before.distance_to(truth) + 1e-4


def test_a_late_sighting_counts_as_one_taken_on_time():
    def run(latency_s):
        profile = replace(REALISTIC, fiducial_latency_s=latency_s)
        plant, sensors, filt = make(start=Pose2D(0.25, 0.2, 0.0), seed=5, profile=profile)
        drive(plant, sensors, filt, (0, 0, 0), 1.0)
        drive(plant, sensors, filt, (0.0, 0.1, 0.0), 1.0)
        drive(plant, sensors, filt, (0, 0, 0), 0.5)
        return filt
    on_time, late = run(0.0), run(0.030)
    assert late.stats.fiducials_accepted == on_time.stats.fiducials_accepted > 3
    assert late.pose.distance_to(on_time.pose) < 1e-9
    assert np.allclose(late.covariance, on_time.covariance, atol=1e-15)


def test_same_seed_same_estimate():
    def run(seed):
        plant, sensors, filt = make(start=Pose2D(0.25, 0.25, 0.0), seed=seed)
        drive(plant, sensors, filt, (0.1, 0.1, 0.5), 2.0)
        return filt.pose, tuple(filt.radius_scale)
    assert run(3) == run(3)
    assert run(3) != run(4)


def test_ideal_sensors_track_exactly_and_learn_radii():
    profile = replace(load_noise_profile('ideal'), wheel_radius_error=0.01)
    plant, sensors, filt = make(seed=6, profile=profile)
    for twist in ((0.2, 0, 0), (0, 0.2, 0), (0, 0, 1.0)):
        drive(plant, sensors, filt, twist, 2.0)
    true_scale = plant.wheel_radii_m / 0.029
    assert np.allclose(filt.radius_scale, true_scale, atol=2e-4)
    assert filt.pose.distance_to(plant.true_pose()) < 1e-3


def test_orderer_puts_the_gyro_before_the_encoder_reading_it_covers():
    from omnifleet_core.estimation import EncoderSample, GyroSample
    from omnifleet_core.estimation.ordering import MeasurementOrderer, counts_from_wheel_angles
    o = MeasurementOrderer(gyro_wait_s=0.1)
    o.add_encoders(0.99, (0, 0, 0))            # no gyro seen yet: passes straight
    assert [m.t_s for m in o.ready()] == [0.99]
    o.add_gyro(1.00, 0.5)                      # starts the gyro clock
    o.add_encoders(1.01, (1, 2, 3))            # waits for its gyro
    assert o.ready() == []
    o.add_gyro(1.01, 0.7)
    out = o.ready()
    assert [type(m) for m in out] == [GyroSample, EncoderSample]
    assert out[0].period_s == pytest.approx(0.01) and out[0].rate_rad_s == 0.7
    o.add_encoders(1.02, (2, 3, 4))            # its gyro is lost: released once 0.1 s older
    o.add_encoders(1.13, (3, 4, 5))
    assert [m.t_s for m in o.ready()] == [1.02]
    assert counts_from_wheel_angles([2 * math.pi, -math.pi, 0.1], 3960) == (3960.0, -1980.0,
                                                                             pytest.approx(63.025,
                                                                                           abs=1e-3))


def test_a_sighting_older_than_max_delay_is_dropped():
    plant, sensors, filt = make(start=Pose2D(0.25, 0.25, 0.0), seed=1)
    drive(plant, sensors, filt, (0, 0, 0), 1.0, skip_fiducials=True)
    before = filt.pose
    filt.add(FiducialSighting(filt.t_s - 0.6, 0, 0, 0.0, 0.0, 0.0))
    assert filt.stats.fiducials_too_old == 1 and filt.pose == before
    filt.add(FiducialSighting(filt.t_s - 0.2, 0, 0, 0.0, 0.0, 0.0))
    assert filt.stats.fiducials_accepted == 1


def test_codes_along_a_path_are_those_the_camera_can_see():
    from omnifleet_core.estimation import FiducialGrid
    from omnifleet_core.paths import named_path
    grid, view = FiducialGrid(0.5), REALISTIC.fiducial_view_radius_m

    def moved(path, d):
        return [Pose2D(p.x + d, p.y + d, p.theta) for p in named_path(path)]

    # The report's square runs along cell borders, its circle between the codes: nothing to see.
    assert grid.codes_along(named_path('square'), view) == []
    assert grid.codes_along(named_path('circle'), view) == []
    # Moved onto the codes: every code of the 8 m perimeter (0.5 m apart), in driving order, and
    # the circle's four codes at 0, 90, 180 and 270 degrees.
    square = grid.codes_along(moved('square', 0.25), view)
    assert len(square) == 16 and square[:5] == [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4)]
    circle = sorted(grid.codes_along(moved('circle', 0.25), view))
    assert circle == [(4, 8), (8, 4), (8, 12), (12, 8)]
    # The view radius is the threshold: a leg 2.9 cm from a row of codes sees them, 3.1 cm not.
    leg = [Pose2D(0.0, 0.279, 0.0), Pose2D(1.0, 0.279, 0.0)]
    assert grid.codes_along(leg, view) == [(0, 0), (1, 0)]
    assert grid.codes_along([Pose2D(0.0, 0.281, 0.0), Pose2D(1.0, 0.281, 0.0)], view) == []
    # The same codes as the simulated camera names on a drive along a leg 1 cm from them.
    plant = Plant(Pose2D(0.0, 0.26, 0.0), load_noise_profile('ideal'), 1)
    sensors = RobotSensors(plant)
    plant.command(inverse_kinematics(0.2, 0.0, 0.0))
    plant.step(5.0)                     # 1 m: the ideal drive goes exactly where commanded
    seen = {(m.col, m.row) for m in sensors.take(until_s=math.inf)
            if isinstance(m, FiducialSighting)}
    assert seen == set(grid.codes_along([Pose2D(0.0, 0.26, 0.0), Pose2D(1.0, 0.26, 0.0)], view))
    with pytest.raises(ValueError, match='view_radius_m'):
        grid.codes_along(leg, -1.0)


def along_row(plant, sensors, filt, duration_s, tick_s=0.05):
    """Drive +x at 0.1 m/s along the row of codes at y = 0.25, steered on the true pose."""
    for _ in range(int(round(duration_s / tick_s))):
        t = plant.true_pose()
        drive(plant, sensors, filt, (0.1, -2.0 * (t.y - 0.25), -2.0 * t.theta), tick_s, tick_s)


def test_a_lost_filter_relocalizes_from_two_codes_that_agree():
    # The filter starts 0.1 rad off in heading and sure of it (sigma 1 mrad): every sighting fails
    # the gate. Two codes that agree on the motion between them show it is lost: it resets to them.
    start = Pose2D(0.25, 0.25, 0.0)
    plant = Plant(start, REALISTIC, 3)
    sensors = RobotSensors(plant)
    filt = LocalizationFilter(Pose2D(0.25, 0.25, 0.1), plant.time_s, config_for_profile(REALISTIC),
                              counts=tuple(plant.encoder_counts()))
    drive(plant, sensors, filt, (0, 0, 0), 1.0)
    assert filt.stats.fiducials_rejected > 0 and filt.stats.relocalizations == 0
    along_row(plant, sensors, filt, 9.0)                         # over the code at x = 0.75
    drive(plant, sensors, filt, (0, 0, 0), 0.5)
    assert filt.stats.relocalizations == 1
    code, moved_m, turned_rad = filt.last_relocalization
    assert code == (1, 0) and moved_m > 0.0 and turned_rad == pytest.approx(0.1, abs=0.02)
    truth = plant.true_pose()
    assert filt.pose.distance_to(truth) < 0.003
    assert abs(filt.pose.theta - truth.theta) < 0.005
    accepted = filt.stats.fiducials_accepted
    assert accepted > 0                                          # the codes count again
    along_row(plant, sensors, filt, 9.0)                         # and the one at x = 1.25
    assert filt.stats.fiducials_accepted > accepted and filt.stats.relocalizations == 1


def test_one_misplaced_code_seen_again_and_again_does_not_move_the_filter():
    plant, sensors, filt = make(start=Pose2D(0.25, 0.25, 0.0), seed=1)
    drive(plant, sensors, filt, (0, 0, 0), 1.0, skip_fiducials=True)
    before = filt.pose
    for k in range(20):                          # the code (0, 0) printed 5 cm off, seen at rest
        filt.add(FiducialSighting(filt.t_s, 0, 0, -0.05, 0.0, 0.0))
        drive(plant, sensors, filt, (0, 0, 0), 0.05, skip_fiducials=True)
    assert filt.stats.fiducials_rejected == 20 and filt.stats.relocalizations == 0
    assert filt.pose.distance_to(before) < 1e-4
