"""Simulated gyro, encoder frames and floor-fiducial camera (sim/sensors.py)."""
import math

import numpy as np
import pytest

from omnifleet_core.estimation import EncoderSample, FiducialSighting, GyroSample
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.sim import FleetPlant, Plant, load_noise_profile
from omnifleet_core.sim.sensors import FleetSensors, RobotSensors

DEG = math.pi / 180.0


def test_realistic_profile_has_the_sensor_figures():
    p = load_noise_profile('realistic')
    assert p.gyro_rate_hz == 200.0
    assert p.gyro_noise_density_rad_s_sqrt_hz == pytest.approx(0.005 * DEG, rel=1e-4)
    assert p.gyro_turn_on_bias_rad_s == pytest.approx(0.5 * DEG, rel=1e-4)
    assert p.gyro_bias_random_walk_rad_s_sqrt_s == 1e-4
    assert (p.fiducial_grid_m, p.fiducial_view_radius_m, p.fiducial_position_sigma_m,
            p.fiducial_latency_s, p.fiducial_dropout) == (0.5, 0.03, 0.001, 0.030, 0.05)
    assert p.fiducial_yaw_sigma_rad == pytest.approx(0.2 * DEG, rel=1e-4)
    ideal = load_noise_profile('ideal')
    assert ideal.gyro_noise_density_rad_s_sqrt_hz == ideal.gyro_turn_on_bias_rad_s == 0.0
    assert ideal.fiducial_position_sigma_m == ideal.fiducial_dropout == ideal.fiducial_latency_s == 0


def _drive(plant, sensors, twist, duration_s, tick_s=0.05):
    plant.command(inverse_kinematics(*twist))
    out = []
    for _ in range(int(round(duration_s / tick_s))):
        plant.step(tick_s)
        out += sensors.take()
    return out


def test_ideal_gyro_reads_the_true_rate_and_encoder_frames_the_counts():
    plant = Plant(Pose2D(), 'ideal')
    sensors = RobotSensors(plant)
    ms = _drive(plant, sensors, (0.1, 0.0, 0.8), 1.0)
    gyro = [m for m in ms if isinstance(m, GyroSample)]
    enc = [m for m in ms if isinstance(m, EncoderSample)]
    assert len(gyro) == 200 and len(enc) == 100
    assert gyro[-1].rate_rad_s == pytest.approx(0.8, abs=1e-9)
    assert np.allclose(enc[-1].counts, plant.encoder_counts())
    assert sum(g.rate_rad_s * g.period_s for g in gyro) == pytest.approx(
        plant.fleet.yaw_unwrapped_rad[0], abs=1e-9)


def test_gyro_bias_within_turn_on_bound_and_white_noise_sigma():
    fleet = FleetPlant([Pose2D()] * 500, 'realistic', seed=3)
    sensors = FleetSensors(fleet)
    bound = 0.5 * DEG
    assert np.all(np.abs(sensors.gyro_bias_rad_s) <= bound)
    assert np.std(sensors.gyro_bias_rad_s) == pytest.approx(bound / math.sqrt(3), rel=0.15)
    fleet.step(1.0)
    rates = np.array([[m.rate_rad_s for m in sensors.take(i) if isinstance(m, GyroSample)]
                      for i in range(fleet.n)])                          # (robots, 200)
    # At rest: samples = bias (slowly walking) + white noise of density * sqrt(200 Hz).
    white = np.diff(rates, axis=1).std() / math.sqrt(2)
    assert white == pytest.approx(0.005 * DEG * math.sqrt(200), rel=0.05)


def test_fiducials_seen_within_3cm_late_and_sometimes_missed():
    choices = [0.0, 0.01, 0.02, 0.035, 0.05]
    offsets = [choices[i % 5] for i in range(400)]
    fleet = FleetPlant([Pose2D(0.25 + d, 0.25, 0.0) for d in offsets], 'realistic', seed=1)
    sensors = FleetSensors(fleet)
    fleet.step(1.0)
    per_robot = [[m for m in sensors.take(i) if isinstance(m, FiducialSighting)]
                 for i in range(fleet.n)]
    seen = [len(s) for s, d in zip(per_robot, offsets) if d <= 0.03]
    unseen = [len(s) for s, d in zip(per_robot, offsets) if d > 0.03]
    assert sum(unseen) == 0
    frames = 29        # frames at 1/30 .. 29/30 s are available by t = 1 s (30 ms latency)
    assert np.mean(seen) / frames == pytest.approx(0.95, abs=0.01)
    s = per_robot[2][0]
    assert (s.col, s.row) == (0, 0)
    assert s.t_available_s - s.t_s == pytest.approx(0.030)
    xs = np.array([m.x_m for m in per_robot[2]])
    assert xs.mean() == pytest.approx(0.02, abs=2e-4) and xs.std() == pytest.approx(1e-3, rel=0.1)


def test_sensors_leave_the_plant_unchanged_and_are_deterministic_in_any_chunking():
    def run(with_sensors, tick):
        plant = Plant(Pose2D(0.25, 0.25, 0.0), 'realistic', seed=9)
        sensors = RobotSensors(plant) if with_sensors else None
        plant.command(inverse_kinematics(0.1, 0.05, 0.2))
        ms = []
        for _ in range(int(round(2.0 / tick))):
            plant.step(tick)
            if sensors:
                ms += sensors.take()
        return plant.true_pose(), ms
    pose_a, _ = run(False, 0.05)
    pose_b, ms_b = run(True, 0.05)
    assert pose_a == pose_b
    _, ms_c = run(True, 0.01)
    assert len(ms_b) == len(ms_c)
    for a, b in zip(sorted(ms_b, key=lambda m: (m.t_s, type(m).__name__)),
                    sorted(ms_c, key=lambda m: (m.t_s, type(m).__name__))):
        assert type(a) is type(b) and a.t_s == pytest.approx(b.t_s, abs=1e-9)
        if isinstance(a, GyroSample):
            assert a.rate_rad_s == pytest.approx(b.rate_rad_s, abs=1e-9)


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=10, deadline=None)
@given(st.lists(st.integers(min_value=1, max_value=120), min_size=1, max_size=8))
def test_measurements_do_not_depend_on_how_the_plant_is_stepped(chunks_ms):
    # Whole milliseconds: the plant's own slip draws are per 1 ms sub-step.
    chunks = [c * 0.001 for c in chunks_ms]
    total = sum(chunks)

    def run(pieces):
        plant = Plant(Pose2D(0.25, 0.25, 0.0), 'realistic', seed=2)
        sensors = RobotSensors(plant)
        plant.command(inverse_kinematics(0.05, 0.0, 0.4))
        for d in pieces:
            plant.step(d)
        return [(type(m).__name__, round(m.t_s, 9), getattr(m, 'rate_rad_s', None))
                for m in sensors.take()], plant.true_pose()
    chunked, pose_a = run(chunks)
    whole, pose_b = run([total])
    assert pose_a.distance_to(pose_b) < 1e-9
    key = lambda r: (r[1], r[0])  # noqa: E731
    a, b = sorted(chunked, key=key), sorted(whole, key=key)
    assert [r[:2] for r in a] == [r[:2] for r in b]
    for ra, rb in zip(a, b):
        if ra[2] is not None:
            assert ra[2] == pytest.approx(rb[2], abs=1e-9)


def test_gyro_means_are_the_mean_of_the_same_samples_and_leave_the_rest_queued():
    """``gyro_means`` (the mock bridge's imu): per tick and robot, the mean of exactly the samples
    the queue would have held (same draws), their total period, and the other measurements queued
    as before."""
    def fleet():
        plant = FleetPlant([Pose2D(0.25, 0.25, 0.0), Pose2D(1.25, 0.25, 0.5)], 'realistic', seed=4)
        plant.command(0, inverse_kinematics(0.1, 0.0, 0.4))
        plant.command(1, inverse_kinematics(0.0, 0.1, -0.7))
        return plant
    a, b = fleet(), fleet()
    samples = FleetSensors(a, encoder_rate_hz=0.0)
    means = FleetSensors(b, encoder_rate_hz=0.0, gyro_means=True)
    ticks_with_gyro = 0
    for k in range(150):
        tick = 0.02 if k % 7 else 0.043          # now and then a late tick: more samples in it
        a.step(tick)
        b.step(tick)
        for i in range(2):
            queued = samples.take(i)
            gyro = [m for m in queued if isinstance(m, GyroSample)]
            others = means.take(i)
            assert [type(m) for m in others] == [type(m) for m in queued if m not in gyro]
            mean = means.take_gyro_mean(i)
            if not gyro:
                assert mean is None
                continue
            ticks_with_gyro += 1
            period = sum(m.period_s for m in gyro)
            assert mean[1] == pytest.approx(period, abs=1e-12)
            assert mean[0] == pytest.approx(sum(m.rate_rad_s * m.period_s for m in gyro) / period,
                                            abs=1e-12)
            assert means.take_gyro_mean(i) is None                 # taken: nothing left
    assert ticks_with_gyro == 300
