"""Docking core: geometry, relative-pose sensor, coupled kinematics, latched plant, latch, sequence."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from omnifleet_core.docking import (CaptureEnvelope, CoupledBody, DockError, DockGeometry, DockMode,
                                    DockState, LatchEvent, PairOdometry, RelativePoseSensor,
                                    SequenceConfig, SimulatedLatch, dock_mode)
from omnifleet_core.docking.offline import random_first_stage_errors, run_coupled_path, run_docking
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.paths import square_path
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim.plant import FleetPlant

DEG = math.pi / 180


# Geometry ------------------------------------------------------------------------------------------
def test_docked_and_staging_offsets_from_the_footprint():
    lat, lon = DockGeometry(DockMode.LATERAL), DockGeometry(DockMode.LONGITUDINAL)
    assert lat.contact_distance_m == pytest.approx(2 * DEFAULT_ROBOT.footprint_radius_m)
    assert (lat.docked_offset.x, lat.docked_offset.y, lat.docked_offset.theta) == \
        pytest.approx((0.0, 0.30, 0.0))
    assert (lon.docked_offset.x, lon.docked_offset.y) == pytest.approx((-0.30, 0.0))
    assert lat.staging_offset.y == pytest.approx(0.30 + lat.staging_standoff_m)
    # robot_a turned by 90 deg: beside it on its +y side is -x in the map.
    docked = lat.docked_pose(Pose2D(1.0, 2.0, math.pi / 2))
    assert (docked.x, docked.y, docked.theta) == pytest.approx((0.7, 2.0, math.pi / 2))
    assert lat.pair_footprint_radius_m == pytest.approx(0.30)


def test_errors_split_into_gap_and_misalignment():
    lat, lon = DockGeometry(DockMode.LATERAL), DockGeometry(DockMode.LONGITUDINAL)
    e = lat.errors(Pose2D(0.004, 0.35, 0.01))
    assert (e.gap_m, e.misalignment_m, e.heading_rad) == pytest.approx((0.05, 0.004, 0.01))
    e = lon.errors(Pose2D(-0.36, -0.002, 0.0))
    assert (e.gap_m, e.misalignment_m) == pytest.approx((0.06, -0.002))


def test_dock_mode_parsing_names_the_problem():
    assert dock_mode('lateral') is DockMode.LATERAL and dock_mode(1) is DockMode.LONGITUDINAL
    with pytest.raises(ValueError, match='mode: unknown 7'):
        dock_mode(7)
    with pytest.raises(ValueError, match="mode: unknown 'sideways'"):
        dock_mode('sideways')
    with pytest.raises(ValueError, match='staging_standoff_m'):
        DockGeometry(DockMode.LATERAL, staging_standoff_m=0.6)


# Relative-pose sensor ------------------------------------------------------------------------------
def test_sensor_rate_noise_range_and_determinism():
    a, b = Pose2D(1.0, 1.0, 0.3), Pose2D(1.0, 1.0, 0.3).compose(Pose2D(0.05, 0.42, 0.02))
    sensor = RelativePoseSensor(seed=4)
    readings = []
    for k in range(1, 2001):                    # 100 s polled at 50 Hz
        readings += sensor.poll(k * 0.05 / 2.5 * 2.5, a, b)
    assert len(readings) == 2000                # 20 Hz
    xs = np.array([[r.pose.x, r.pose.y, r.pose.theta] for r in readings])
    assert np.mean(xs, axis=0) == pytest.approx([0.05, 0.42, 0.02], abs=2e-4)
    assert np.std(xs[:, 0]) == pytest.approx(0.001, rel=0.1)
    assert np.std(xs[:, 2]) == pytest.approx(0.2 * DEG, rel=0.1)
    again = RelativePoseSensor(seed=4).poll(1.0, a, b)
    assert [r.pose for r in again] == [r.pose for r in readings[:20]]
    far = Pose2D(1.0, 1.0, 0.3).compose(Pose2D(0.0, 0.81, 0.0))       # gap 0.51 m
    assert RelativePoseSensor(seed=4).poll(1.0, a, far) == []


# Coupled kinematics --------------------------------------------------------------------------------
twists = st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-1.0, 1.0))


@settings(max_examples=60, deadline=None)
@given(twists, st.floats(-0.01, 0.01), st.floats(0.29, 0.31), st.floats(-0.02, 0.02),
       st.sampled_from([DockMode.LATERAL, DockMode.LONGITUDINAL]))
def test_member_wheels_agree_with_one_rigid_motion(twist, dx, d, dth, mode):
    rel = Pose2D(dx, d, dth) if mode is DockMode.LATERAL else Pose2D(-d, dx, dth)
    body = CoupledBody.from_relative(rel)
    wheels = body.wheel_speeds(twist)
    assert body.rigid_residual_rad_s(wheels[:3], wheels[3:]) < 1e-9
    # Disagreeing members (robot_b told to stand still while robot_a moves) do fight.
    if max(abs(v) for v in twist) > 0.05:
        assert body.rigid_residual_rad_s(wheels[:3], np.zeros(3)) > 1e-3
    sat, scale = body.saturate(tuple(10 * v for v in twist))
    assert np.max(np.abs(body.wheel_speeds(sat))) <= DEFAULT_ROBOT.max_wheel_speed_rad_s + 1e-9


def test_member_twist_of_a_pure_rotation():
    body = CoupledBody.docked(DockGeometry(DockMode.LATERAL))
    (ta, tb) = body.member_twists((0.0, 0.0, 1.0))
    # robot_a is 0.15 m right of the reference (-y): turning left (ccw) moves it forward, robot_b back.
    assert ta == pytest.approx((0.15, 0.0, 1.0)) and tb == pytest.approx((-0.15, 0.0, 1.0))
    assert body.footprint_radius_m == pytest.approx(0.30)


# Latched plant -------------------------------------------------------------------------------------
def test_latched_pair_stays_rigid_and_reports_the_fight():
    plant = FleetPlant([Pose2D(0, 0, 0), Pose2D(0.0, 0.30, 0.0)], 'realistic', seed=2)
    plant.couple(0, 1)
    offset = plant.true_pose(1).relative_to(plant.true_pose(0))
    plant.command(0, inverse_kinematics(0.1, 0.0, 0.0))
    plant.command(1, inverse_kinematics(-0.1, 0.05, 0.5))        # fights robot_a
    for _ in range(40):
        plant.step(0.05)
        rel = plant.true_pose(1).relative_to(plant.true_pose(0))
        assert (rel.x, rel.y, rel.theta) == pytest.approx((offset.x, offset.y, offset.theta), abs=1e-9)
    assert plant.fight_rad_s(0) > 0.5
    plant.uncouple(0)
    plant.step(1.0)
    rel = plant.true_pose(1).relative_to(plant.true_pose(0))
    assert abs(rel.y - offset.y) > 0.01                          # free again


def test_latched_pair_moves_with_agreeing_commands_and_no_fight():
    body = CoupledBody.docked(DockGeometry(DockMode.LONGITUDINAL))
    start = Pose2D(1.0, 1.0, 0.0)
    plant = FleetPlant(list(body.member_poses(start)), 'ideal')
    plant.couple(0, 1)
    odom = PairOdometry(body, start, plant.encoder_counts(0), plant.encoder_counts(1))
    ta, tb = body.member_twists((0.1, 0.05, 0.3))
    plant.command(0, inverse_kinematics(*ta))
    plant.command(1, inverse_kinematics(*tb))
    plant.step(2.0)
    assert plant.fight_rad_s(0) < 1e-9
    pair = body.pair_pose_from_a(plant.true_pose(0))
    assert pair.theta == pytest.approx(0.6, abs=1e-6)
    est = odom.update(plant.encoder_counts(0), plant.encoder_counts(1))
    assert (est.x, est.y, est.theta) == pytest.approx((pair.x, pair.y, pair.theta), abs=1e-6)


# Latch ---------------------------------------------------------------------------------------------
def test_capture_envelope_reasons():
    env = CaptureEnvelope()
    g = DockGeometry(DockMode.LATERAL)
    assert env.miss_reason(g.errors(Pose2D(0.004, 0.30, 0.9 * DEG)), 0.04) is None
    reason = env.miss_reason(g.errors(Pose2D(0.006, 0.30, 1.5 * DEG)), 0.06)
    assert 'longitudinal error +6.0 mm' in reason and 'heading error +1.50 deg' in reason \
        and 'closing speed 0.060' in reason


@pytest.mark.parametrize('misalignment, speed, event', [(0.002, 0.03, LatchEvent.ENGAGED),
                                                        (0.008, 0.03, LatchEvent.BUMPED),
                                                        (0.0, 0.08, LatchEvent.BUMPED)])
def test_simulated_latch_engages_only_inside_the_envelope(misalignment, speed, event):
    g = DockGeometry(DockMode.LATERAL)
    plant = FleetPlant([Pose2D(), Pose2D(misalignment, 0.31, 0.0)], 'ideal')
    latch = SimulatedLatch(plant, 0, 1, g)
    latch.arm()
    plant.command(1, inverse_kinematics(0.0, -speed, 0.0))
    events = []
    for _ in range(400):
        plant.step(0.005)
        events.append(latch.update())
        if events[-1] is not LatchEvent.NONE:
            break
    assert events[-1] is event
    assert latch.engaged == (event is LatchEvent.ENGAGED)
    if event is LatchEvent.BUMPED:
        assert latch.true_errors().gap_m == pytest.approx(0.01, abs=1e-3)    # pushed back
        assert latch.contacts[-1].reason


# Sequence (offline runs over the simulator) -----------------------------------------------------------
@pytest.mark.parametrize('mode', [DockMode.LATERAL, DockMode.LONGITUDINAL])
@pytest.mark.parametrize('error', [Pose2D(0.1, 0.1, 10 * DEG), Pose2D(-0.1, -0.1, -10 * DEG),
                                   Pose2D(0.1, -0.1, 10 * DEG)])
def test_docks_from_first_stage_errors_within_the_goal(mode, error):
    run = run_docking(mode, error, 'realistic', seed=5)
    assert run.success, run.message
    assert run.retries == 0 and run.bumps == 0
    t = run.truth_at_latch
    assert abs(t.misalignment_m) <= 0.002 and abs(t.heading_rad) <= 0.5 * DEG
    assert abs(t.gap_m) <= 0.002
    assert 3.0 < run.duration_s < 30.0


def test_a_deliberate_miss_retries_and_then_succeeds():
    run = run_docking(DockMode.LATERAL, Pose2D(0.03, -0.05, 5 * DEG), 'realistic', seed=1,
                      sequence=SequenceConfig(miss_attempts=1))
    assert run.success, run.message
    assert run.retries == 1 and run.bumps == 1
    assert re.search(r'longitudinal error \+(9|10)\.\d mm', run.misses[0]), run.misses
    assert abs(run.truth_at_latch.misalignment_m) <= 0.002


def test_too_many_misses_fail_with_the_reason():
    run = run_docking(DockMode.LONGITUDINAL, Pose2D(0.0, 0.0, 0.0), 'realistic', seed=1,
                      sequence=SequenceConfig(miss_attempts=9, max_retries=2))
    assert not run.success
    assert run.error_code is DockError.LATCH_FAILED
    assert 'latch missed 3 times' in run.message
    assert re.search(r'lateral error \+(9|10)\.\d mm', run.message), run.message
    assert run.bumps == 3


def test_first_stage_errors_are_bounded_and_reproducible():
    e = random_first_stage_errors(200, seed=3)
    assert e == random_first_stage_errors(200, seed=3)
    assert max(abs(p.x) for p in e) <= 0.1 and max(abs(p.theta) for p in e) <= 10 * DEG
    assert max(abs(p.y) for p in e) > 0.09


def test_coupled_pair_follows_the_square():
    square = [Pose2D(p.x / 2, p.y / 2, p.theta) for p in square_path()]      # 1 m sides
    run = run_coupled_path(square, DockMode.LATERAL, 'ideal')
    assert run.reached
    assert run.metrics.max_deviation_m < 0.005 and run.fight_max_rad_s < 1e-6
    assert run.metrics.final_position_error_m < 0.011


def test_bumps_are_detected_from_the_sensor_against_odometry():
    from omnifleet_core.docking import BumpDetector
    g = DockGeometry(DockMode.LATERAL)
    docked = g.docked_offset
    out = g.outward

    def at(gap_m, across_m=0.0):
        return Pose2D(docked.x + out[0] * gap_m + out[1] * across_m,
                      docked.y + out[1] * gap_m - out[0] * across_m, docked.theta)
    d = BumpDetector(g)
    assert d.check(at(0.002), at(0.003)) is None              # sensor noise: no bump
    assert d.check(at(0.10), at(0.12)) is None                # far from contact: not a rebound
    bump = d.check(at(0.0, 0.008), at(0.010, 0.008))          # sprung back 1 cm at contact
    assert bump is not None and abs(bump.jump_m - 0.010) < 1e-9 and d.bumps == 1
    assert 'longitudinal error +8.0 mm' in bump.reason, bump.reason
    assert d.check(at(0.0), at(0.012)) is None                # still the same contact
    assert d.check(at(0.03), at(0.03)) is None                # backed off: separated
    assert d.check(at(0.0), at(0.011)) is not None and d.bumps == 2


def test_a_sensed_rebound_while_interlocking_is_a_miss():
    from omnifleet_core.docking import DockingSequence, RelativePoseReading
    g = DockGeometry(DockMode.LATERAL)
    seq = DockingSequence(g)
    seq.state = DockState.INTERLOCKING
    seq.update(0.0, None, [RelativePoseReading(0.0, g.docked_offset)], False)
    ux, uy = g.outward
    back = Pose2D(g.docked_offset.x + 0.01 * ux, g.docked_offset.y + 0.01 * uy, g.docked_offset.theta)
    _, status = seq.update(0.05, Pose2D(), [RelativePoseReading(0.05, back)], False)
    assert status.retry == 1 and status.state is DockState.STAGING and seq.bumps == 1
    assert 'pushed back 10.0 mm' in status.misses[0], status.misses


def test_a_continued_push_after_a_bump_is_the_same_bump():
    g = DockGeometry(DockMode.LATERAL)
    plant = FleetPlant([Pose2D(), Pose2D(0.008, 0.31, 0.0)], 'ideal')
    latch = SimulatedLatch(plant, 0, 1, g)
    latch.arm()
    plant.command(1, inverse_kinematics(0.0, -0.035, 0.0))      # keeps pushing for 0.9 s
    for _ in range(180):
        plant.step(0.005)
        latch.update()
    assert latch.bumps == 1 and not latch.engaged
    assert latch.true_errors().gap_m > -0.001                     # never pressed through
    plant.command(1, inverse_kinematics(0.0, 0.035, 0.0))        # back off 3.5 cm ...
    for _ in range(200):
        plant.step(0.005)
        latch.update()
    plant.command(1, inverse_kinematics(0.0, -0.035, 0.0))       # ... and come again: a new bump
    for _ in range(300):
        plant.step(0.005)
        latch.update()
    assert latch.bumps == 2


def _interlock(seq, g, speed_mps: float, until_s: float, dt_s: float = 0.05):
    """Feed ``seq`` (interlocking from the staging standoff) a robot_b that closes in at
    ``speed_mps``, sensor and odometry agreeing; the statuses, one per tick."""
    from omnifleet_core.docking import RelativePoseReading
    ux, uy = g.outward
    d = g.docked_offset
    c, s = math.cos(d.theta), math.sin(d.theta)
    step = speed_mps * dt_s
    odom = Pose2D(-(c * ux + s * uy) * step, -(-s * ux + c * uy) * step, 0.0)   # in robot_b's frame
    out, t = [], 0.0
    while t <= until_s:
        gap = max(0.0005, g.staging_standoff_m - speed_mps * t)
        at = Pose2D(d.x + gap * ux, d.y + gap * uy, d.theta)
        _, status = seq.update(t, odom if t > 0 else None, [RelativePoseReading(t, at)], False)
        out.append((t, status))
        if status.state is not DockState.INTERLOCKING:
            break
        t += dt_s
    return out


def test_an_interlock_that_closes_in_slowly_is_given_the_time_and_a_stalled_one_misses():
    from omnifleet_core.docking import DockingSequence
    g = DockGeometry(DockMode.LATERAL)
    config = SequenceConfig()
    limit = g.staging_standoff_m / 0.035 + config.interlock_margin_s
    # A third of the closing speed (a loaded computer's robot): still closing in at 1.5 x the limit.
    seq = DockingSequence(g, config)
    seq.state = DockState.INTERLOCKING
    statuses = _interlock(seq, g, 0.035 / 3, 1.5 * limit)
    assert all(s.state is DockState.INTERLOCKING for _, s in statuses), statuses[-1]
    # Standing still (no closer for longer than the stall time): missed at the limit.
    seq = DockingSequence(g, config)
    seq.state = DockState.INTERLOCKING
    t, status = _interlock(seq, g, 0.0, 2 * limit)[-1]
    assert status.state is DockState.STAGING and status.retry == 1
    assert limit < t <= limit + 0.1
    assert re.search(r'no latch after \d+\.\d s of closing in \(estimated gap 1\d\d\.\d mm, not 5 mm '
                     r'closer in the last 2 s\)', status.misses[0]), status.misses
    # Creeping on without end: missed at interlock_limit_factor x the limit.
    seq = DockingSequence(g, SequenceConfig(interlock_limit_factor=1.2))
    seq.state = DockState.INTERLOCKING
    t, status = _interlock(seq, g, 0.035 / 3, 2 * limit)[-1]
    assert status.state is DockState.STAGING and 1.2 * limit < t <= 1.2 * limit + 0.1


def test_a_bad_interlock_limit_factor_is_refused():
    with pytest.raises(ValueError, match='interlock_limit_factor'):
        SequenceConfig(interlock_limit_factor=0.5)
