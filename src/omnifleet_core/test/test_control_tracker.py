"""The segment tracker (control/tracker.py) and its velocity profile (control/profile.py)."""
import math

import numpy as np
import pytest

from omnifleet_core.control import make_controller
from omnifleet_core.control.profile import PathProfile, ReferenceState
from omnifleet_core.estimation.sim_source import FusedPoseSource
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.paths import REPORT_PATHS, UNTUNED_PATHS, named_path
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim.plant import Plant
from omnifleet_core.tracking import drive_compensation_options, run_tracking


@pytest.mark.parametrize('path', list(REPORT_PATHS))
def test_tracker_on_report_paths_ideal(path):
    run = run_tracking(named_path(path), 'tracker', 'ideal', seed=0, path_name=path)
    assert run.reached
    assert run.metrics.odom_max_deviation_m < 1e-3
    assert run.metrics.final_position_error_m < 2e-3
    assert run.metrics.final_heading_error_rad < 0.02


@pytest.mark.parametrize('path', list(UNTUNED_PATHS))
def test_tracker_keeps_accuracy_on_untuned_paths_realistic(path):
    run = run_tracking(named_path(path), 'tracker', 'realistic', seed=7, path_name=path)
    assert run.reached
    assert run.metrics.odom_max_deviation_m < 3e-3


def test_tracker_beats_seed_on_square_realistic():
    # In the odometry frame, as the paper measured (the controller's own estimate).
    wps = named_path('square')
    seed = run_tracking(wps, 'seed', 'realistic', seed=2)
    ours = run_tracking(wps, 'tracker', 'realistic', seed=2)
    assert ours.reached and seed.reached
    assert ours.metrics.odom_max_deviation_m * 3 < seed.metrics.odom_max_deviation_m
    assert ours.duration_s < 1.1 * seed.duration_s


def test_tracker_beats_seed_on_ground_truth_with_fused_localization():
    # The controller's real accuracy: ground truth, each controller following the fused estimate
    # (encoders, gyro, floor codes) on the report's square moved onto the codes (cell centres).
    wps = [Pose2D(p.x + 0.25, p.y + 0.25, p.theta) for p in named_path('square')]
    seed = run_tracking(wps, 'seed', 'realistic', seed=2, pose_source=FusedPoseSource())
    ours = run_tracking(wps, 'tracker', 'realistic', seed=2, pose_source=FusedPoseSource())
    assert ours.reached and seed.reached
    assert ours.metrics.max_deviation_m * 3 < seed.metrics.max_deviation_m, (
        ours.metrics.max_deviation_m, seed.metrics.max_deviation_m)
    assert ours.metrics.max_deviation_m < 3e-3, ours.metrics
    # "Reached" is the controller's verdict on its estimate; the truth must be at the goal too.
    assert ours.metrics.final_position_error_m < 0.005, ours.metrics
    assert ours.duration_s < 1.1 * seed.duration_s


def test_wheel_gain_estimate_converges_to_plant_gains():
    ctrl = make_controller('tracker', **drive_compensation_options('realistic'))
    run_tracking(named_path('square'), ctrl, 'realistic', seed=5)
    true_gain = Plant(Pose2D(), 'realistic', seed=5).fleet.motor_gain[0]
    np.testing.assert_allclose(ctrl.gains, true_gain, atol=0.01)


def test_dead_zone_inverse_matches_plant_map():
    ctrl = make_controller('tracker', pwm_dead_zone=0.1)
    w0 = DEFAULT_ROBOT.no_load_speed_rad_s
    linear = np.array([3.0, -0.5, 0.02])
    cmd = ctrl._dead_zone_command(linear)  # the nominal model before any identification
    duty = cmd / w0
    effective = np.sign(duty) * np.maximum(0, np.abs(duty) - 0.1) / 0.9 * w0
    np.testing.assert_allclose(effective[:2], linear[:2], rtol=1e-12)
    assert abs(cmd[2]) < 0.1 * w0 and np.sign(cmd[2]) == 1     # linear band through zero


def test_commands_stay_within_wheel_limit_when_saturated():
    # Fast turning while translating: the profile and the saturation must keep every wheel in range.
    wps = [Pose2D(0, 0, 0), Pose2D(0.5, 0.0, math.pi), Pose2D(0.5, 0.5, -math.pi / 2)]
    run = run_tracking(wps, 'tracker', 'realistic', seed=1, max_speed_mps=0.28)
    assert run.reached
    peak = max(max(abs(w) for w in s.commanded_rad_s) for s in run.samples)
    assert peak <= DEFAULT_ROBOT.max_wheel_speed_rad_s + 1e-9
    assert run.metrics.odom_max_deviation_m < 3e-3


def test_timed_waypoint_is_not_reached_early():
    wps = [Pose2D(0, 0, 0), Pose2D(1.0, 0, 0), Pose2D(2.0, 0, 0)]
    run = run_tracking(wps, 'tracker', 'ideal', earliest_arrival_s=[12.0, 0.0])
    assert run.reached
    first = next(s.t_s for s in run.samples if s.odom.x >= 1.0 - 1e-3)
    assert first >= 12.0 - 0.2
    assert run.duration_s > 17.0                 # 1 m more after 12 s at <= 0.2 m/s


def test_profile_stops_at_sharp_corner_and_keeps_speed_on_gentle_one():
    start = Pose2D()
    square = PathProfile(start, [Pose2D(1, 0), Pose2D(1, 1)], 0.2, 0.5, 0.02, 0.25, 0.1)
    assert square.end_speed_mps[0] == pytest.approx(0.02 / math.sqrt(2))
    assert square.end_speed_mps[1] == 0.0
    gentle = PathProfile(start, [Pose2D(1, 0), Pose2D(2, 0.05)], 0.2, 0.5, 0.02, 0.25, 0.1)
    assert gentle.end_speed_mps[0] == pytest.approx(0.2)


def test_profile_respects_acceleration_and_ends_at_rest():
    prof = PathProfile(Pose2D(), [Pose2D(1, 0)], 0.2, 0.5, 0.02, 0.25, 0.1)
    state = ReferenceState()
    speeds = []
    for _ in range(200):
        prof.advance(state, 0.05)
        speeds.append(state.speed_mps)
        if state.finished:
            break
    assert state.finished and prof.pose(state).x == pytest.approx(1.0)
    assert max(speeds) == pytest.approx(0.2)
    assert max(np.diff([0.0] + speeds)) <= 0.5 * 0.05 + 1e-12


@pytest.mark.parametrize('option,value', [('accel_mps2', 0.0), ('pwm_dead_zone', 1.0),
                                          ('k_cross', -1.0), ('wheel_budget', 0.0)])
def test_bad_options_are_rejected(option, value):
    with pytest.raises(ValueError, match=option):
        make_controller('tracker', **{option: value})


def test_commanded_twist_is_finite_from_first_tick():
    c = make_controller('tracker', motor_time_constant_s=0.07, pwm_dead_zone=0.1)
    c.start([Pose2D(1, 0, 0)], Pose2D())
    cmd, st = c.update(Pose2D(), 0.0, 0.05)
    assert all(math.isfinite(v) for v in (cmd.vx, cmd.vy, cmd.wz)) and not st.done
    w = inverse_kinematics(cmd.vx, cmd.vy, cmd.wz)
    assert max(abs(w)) <= DEFAULT_ROBOT.max_wheel_speed_rad_s


def test_tracker_without_drive_model_still_finishes():
    # Nobody told it about the lag and the dead zone: the integral terms must still get it home.
    run = run_tracking(named_path('square'), 'tracker', 'realistic', seed=0,
                       controller_options={'motor_time_constant_s': 0.0, 'pwm_dead_zone': 0.0})
    assert run.reached
    assert run.metrics.odom_max_deviation_m < 0.01


def test_tracker_with_timer_jitter_uses_measured_dt():
    run = run_tracking(named_path('uneven_legs'), 'tracker', 'realistic', seed=3,
                       period_jitter_s=0.015)
    dts = np.diff([s.t_s for s in run.samples])
    assert dts.min() < 0.04 and dts.max() > 0.06
    assert run.reached and run.metrics.odom_max_deviation_m < 3e-3


def test_drive_identification_recovers_lag_dead_zone_and_gains():
    # Told nothing (tau 0, dead zone 0), the tracker must find the realistic drive: 70 ms, 10 %.
    ctrl = make_controller('tracker', motor_time_constant_s=0.0, pwm_dead_zone=0.0)
    run = run_tracking(named_path('turn_translate'), ctrl, 'realistic', seed=4)
    assert run.reached
    assert ctrl.drive.tau_s == pytest.approx(0.07)
    assert ctrl.drive.dead_zone == pytest.approx(0.10)
    np.testing.assert_allclose(ctrl.gains, Plant(Pose2D(), 'realistic', seed=4).fleet.motor_gain[0],
                               atol=0.01)
    assert run.metrics.odom_max_deviation_m < 3e-3


def test_identification_off_keeps_the_nominal_model():
    ctrl = make_controller('tracker', motor_time_constant_s=0.0, pwm_dead_zone=0.0,
                           identify_drive=False)
    run_tracking(named_path('turn_translate'), ctrl, 'realistic', seed=4)
    assert (ctrl.drive.tau_s, ctrl.drive.dead_zone) == (0.0, 0.0)


def test_identified_drive_is_kept_across_goals():
    ctrl = make_controller('tracker', motor_time_constant_s=0.0, pwm_dead_zone=0.0)
    run_tracking(named_path('turn_translate'), ctrl, 'realistic', seed=4)
    identified = (ctrl.drive.tau_s, ctrl.drive.dead_zone)
    ctrl.start([Pose2D(1.0, 0.0)], Pose2D())
    assert (ctrl.drive.tau_s, ctrl.drive.dead_zone) == identified == (0.07, 0.10)


def drive_goals(ctrl, plant: Plant, goals, rng, limit_s: float = 20.0) -> list[float | None]:
    """Drive ``plant`` (odometry = truth: the ideal profile) through ``goals`` with one controller, as
    the navigate server does (20 Hz +- 20 ms jitter); each goal's time to done [s], None if not done."""
    pose = plant.true_pose()
    times = []
    for goal in goals:
        ctrl.start([goal], pose, 0.25, 0.01, 0.02)
        t, dt, done_at = 0.0, 0.05, None
        while t < limit_s:
            pose = plant.true_pose()
            cmd, status = ctrl.update(pose, t, dt)
            if status.done:
                done_at = t
                break
            plant.command(inverse_kinematics(cmd.vx, cmd.vy, cmd.wz))
            dt = 0.05 + rng.uniform(-0.02, 0.02)
            plant.step(dt)
            t += dt
        times.append(done_at)
    return times


# Cell to cell in a 0.5 m grid, turning a quarter each time: the fleet planner's step goals.
HOPS = [Pose2D(0.25 + 0.5 * (k % 3), 0.25 + 0.5 * (k // 3 % 2), (k % 2) * math.pi / 2)
        for k in range(1, 13)]


@pytest.mark.parametrize('scale', [0.3, 0.5, 1.4])
def test_a_slow_or_fast_drive_is_identified_as_a_gain_and_every_goal_finishes(scale):
    # A robot whose wheels all run at `scale` of their nominal speed (a weak battery): the
    # identifier must see a gain, not a dead zone (a dead-zone model on a drive without one makes
    # the robot hunt around its goal), and every goal must end.
    plant = Plant(Pose2D(0.25, 0.25, 0.0), 'ideal')
    plant.fleet.speed_scale[:] = scale
    ctrl = make_controller('tracker', **drive_compensation_options('ideal'))
    times = drive_goals(ctrl, plant, HOPS, np.random.default_rng(0))
    assert None not in times, times
    assert ctrl.drive.dead_zone == 0.0
    np.testing.assert_allclose(ctrl.gains, scale, rtol=0.03)


def test_a_wrong_drive_model_still_arrives_and_stops():
    # Told a 25 % dead zone the drive does not have, and kept from identifying the real one: the
    # corrections overshoot near the goal, so inside the tolerances the tracker must stop trying.
    plant = Plant(Pose2D(0.25, 0.25, 0.0), 'ideal')
    ctrl = make_controller('tracker', motor_time_constant_s=0.0, pwm_dead_zone=0.25,
                           identify_drive=False)
    times = drive_goals(ctrl, plant, HOPS[:6], np.random.default_rng(1))
    assert None not in times, times
    truth = plant.true_pose()
    assert truth.distance_to(HOPS[5]) < 0.01
    np.testing.assert_allclose(plant.wheel_speeds, 0.0, atol=1e-6)


def test_farthest_from_path_measures_to_the_nearest_segment():
    from omnifleet_core.tracking import distances_from_path, farthest_from_path
    square = [Pose2D(0, 0), Pose2D(2, 0), Pose2D(2, 2), Pose2D(0, 2), Pose2D(0, 0)]
    np.testing.assert_allclose(distances_from_path([Pose2D(1, 0.01), Pose2D(1, 1), Pose2D(2.3, -0.4)],
                                                   square), [0.01, 1.0, 0.5])
    assert farthest_from_path([Pose2D(1, 0), Pose2D(2, 1.5)], square) == pytest.approx(0.0)
    assert farthest_from_path([Pose2D(1, 0.01), Pose2D(1, 1)], square) == pytest.approx(1.0)
    # Beyond a corner: the distance to the corner, not to the side's extension.
    assert farthest_from_path([Pose2D(2.3, -0.4)], square) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        farthest_from_path([], square)


def test_a_held_robot_teaches_the_drive_model_nothing():
    # The robot does not move for 3 s of commands well above any dead zone (held by a wall, stopped
    # by its bridge's watchdog while the commands came late): that is no drive model. The bank keeps
    # the nominal model and unit gains, and afterwards still tracks the real drive.
    from omnifleet_core.control.drive_model import DriveIdentifier
    w0 = DEFAULT_ROBOT.no_load_speed_rad_s
    drive = DriveIdentifier(w0, 0.07, 0.10)
    command = np.array([0.7, -0.7, 0.0]) * w0
    small = np.array([0.2, -0.2, 0.05]) * w0
    dt = 0.05
    for k in range(60):
        drive.observe(command if k % 3 else small, np.zeros(3), dt)
    assert (drive.tau_s, drive.dead_zone) == (0.07, 0.10), drive.describe()
    np.testing.assert_allclose(drive.gains, 1.0, atol=0.05)
    # Released: the wheels follow the nominal drive again and nothing is mistaken for it.
    reference = DriveIdentifier(w0, 0.07, 0.10, identify=False)
    for _ in range(40):
        before = reference.speed.copy()
        reference.observe(command, None, dt)
        measured = (before + reference.speed)[0] * 0.5 * dt
        drive.observe(command, measured, dt)
    assert (drive.tau_s, drive.dead_zone) == (0.07, 0.10), drive.describe()


def test_truth_figures_judge_the_moving_part_of_a_recorded_track():
    from omnifleet_core.tracking import truth_figures
    line = [Pose2D(0, 0), Pose2D(1, 0)]
    # At rest 1 s at the start, 1 m along y = 0.01 .. 0.03, at rest 1 s at the end (0.98, 0.03).
    track = ([Pose2D(0, 0)] * 10 + [Pose2D(0.1 * k, 0.01 + 0.02 * k / 9) for k in range(1, 10)]
             + [Pose2D(0.98, 0.03, 0.1)] * 10)
    stamps = [0.1 * k for k in range(len(track))]
    f = truth_figures(track, stamps, line)
    assert f.max_deviation_m == pytest.approx(0.03)
    moving = [0.0] + [0.01 + 0.02 * k / 9 for k in range(1, 10)] + [0.03]
    assert f.rmse_m == pytest.approx(math.sqrt(sum(d * d for d in moving) / len(moving)))
    assert f.final_position_error_m == pytest.approx(math.hypot(0.02, 0.03))
    assert f.final_heading_error_rad == pytest.approx(0.1)
    assert f.moving_s == pytest.approx(1.0)      # the last at rest at the start (0.9 s) .. the first at the end
    with pytest.raises(ValueError, match='stamps_s'):
        truth_figures(track, stamps[:-1], line)
    with pytest.raises(ValueError, match='never moved'):
        truth_figures([Pose2D(0, 0)] * 3, [0, 1, 2], line)


# A serial robot's staging move on a machine at load 40 (CI): along the aisle of row 4 (0.5 m wide,
# racks either side), facing across it, with the control loop's round trip at 0.4-1 s.
AISLE = [Pose2D(3.75, 2.25, -math.pi / 2), Pose2D(3.20, 2.25, -math.pi / 2)]


def _across_aisle_m(run) -> float:
    return max(abs(s.truth.y - AISLE[0].y) for s in run.samples)


@pytest.mark.parametrize('delay_s', [0.4, 0.6, 1.0])
@pytest.mark.parametrize('seed', [0, 1])
def test_a_tracker_told_of_a_long_loop_delay_slows_down_and_stays_in_its_aisle(delay_s, seed):
    told = run_tracking(AISLE, 'tracker', 'realistic', seed, max_speed_mps=0.15,
                        loop_delay_s=delay_s, period_jitter_s=0.02)
    assert told.reached and _across_aisle_m(told) < 0.015, (told.reached, _across_aisle_m(told))
    assert told.metrics.final_position_error_m < 0.03      # it stops on a pose that old
    # Not told, the same loop swings the robot 0.1-0.2 m across the aisle (into the racks).
    blind = run_tracking(AISLE, 'tracker', 'realistic', seed, max_speed_mps=0.15,
                         loop_delay_s=delay_s, period_jitter_s=0.02, tell_delay=False)
    assert _across_aisle_m(blind) > 0.08


def test_a_short_loop_delay_changes_nothing():
    for delay_s in (0.0, 0.2):
        told = run_tracking(AISLE, 'tracker', 'realistic', 3, max_speed_mps=0.15, loop_delay_s=delay_s)
        blind = run_tracking(AISLE, 'tracker', 'realistic', 3, max_speed_mps=0.15, loop_delay_s=delay_s,
                             tell_delay=False)
        assert [s.truth for s in told.samples] == [s.truth for s in blind.samples]


def test_the_delay_scale_holds_gain_times_delay_beyond_the_margin():
    ctrl = make_controller('tracker', DEFAULT_ROBOT, delay_margin_s=0.25)
    for delay_s, scale in ((0.0, 1.0), (0.25, 1.0), (0.5, 0.5), (1.0, 0.25), (math.inf, 0.0),
                           (math.nan, 0.0)):
        ctrl.loop_delay_s = delay_s
        assert ctrl.delay_scale == pytest.approx(scale)
    with pytest.raises(ValueError, match='delay_margin_s'):
        make_controller('tracker', DEFAULT_ROBOT, delay_margin_s=0.0)
