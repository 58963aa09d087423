"""The seed report's go-to-pose controller (control/seed.py): switching, halting, paths."""
import math

import pytest

from omnifleet_core.control import make_controller
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.paths import REPORT_PATHS, named_path
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.tracking import run_tracking


def _seed(waypoints, start=Pose2D(), **kw):
    c = make_controller('seed', switch_threshold_m=0.03)
    c.start(waypoints, start, max_speed_mps=0.2, **kw)
    return c


def test_switches_only_when_distance_below_threshold():
    c = _seed([Pose2D(1.0, 0.0), Pose2D(1.0, 1.0)])
    _, st = c.update(Pose2D(1.0 - 0.031, 0.0), 0.0, 0.05)      # S = 31 mm >= S_th
    assert st.target_index == 0
    _, st = c.update(Pose2D(1.0 - 0.029, 0.0), 0.05, 0.05)     # S = 29 mm < S_th
    assert st.target_index == 1
    assert not st.done


def test_body_velocity_points_at_goal_with_speed_v():
    c = _seed([Pose2D(0.0, 2.0, 0.3)], start=Pose2D(0.0, 0.0, 0.3))
    theta = 0.3
    cmd, _ = c.update(Pose2D(0.0, 0.0, theta), 0.0, 0.05)
    psi = math.pi / 2 - theta                                  # alpha_d - theta
    assert math.hypot(cmd.vx, cmd.vy) == pytest.approx(0.2, rel=1e-9)
    assert math.atan2(cmd.vy, cmd.vx) == pytest.approx(psi, abs=1e-9)
    assert cmd.wz == pytest.approx(0.0, abs=1e-12)             # no heading error


def test_halts_inside_tolerance_on_last_waypoint():
    c = _seed([Pose2D(1.0, 0.0)], position_tolerance_m=0.01)
    cmd, st = c.update(Pose2D(0.995, 0.0), 0.0, 0.05)
    assert st.done and (cmd.vx, cmd.vy, cmd.wz) == (0.0, 0.0, 0.0)


def test_final_approach_never_slower_than_minimum_speed():
    c = _seed([Pose2D(1.0, 0.0)], position_tolerance_m=0.01)
    cmd, st = c.update(Pose2D(0.985, 0.0), 0.0, 0.05)          # S / approach_time = 0.03 m/s
    assert not st.done
    assert math.hypot(cmd.vx, cmd.vy) == pytest.approx(0.06, rel=1e-9)


def test_waits_for_earliest_arrival_before_switching():
    c = _seed([Pose2D(1.0, 0.0), Pose2D(2.0, 0.0)], earliest_arrival_s=[10.0, 0.0])
    cmd, st = c.update(Pose2D(0.99, 0.0), 5.0, 0.05)           # inside S_th but early
    assert st.target_index == 0 and math.hypot(cmd.vx, cmd.vy) == 0.0
    _, st = c.update(Pose2D(0.99, 0.0), 10.0, 0.05)
    assert st.target_index == 1


def test_commands_respect_wheel_limit():
    c = make_controller('seed')
    c.start([Pose2D(5.0, 5.0, 3.0)], Pose2D(), max_speed_mps=0.28)
    cmd, _ = c.update(Pose2D(), 0.0, 0.05)
    w = inverse_kinematics(cmd.vx, cmd.vy, cmd.wz)
    assert max(abs(w)) <= DEFAULT_ROBOT.max_wheel_speed_rad_s + 1e-9


@pytest.mark.parametrize('path', list(REPORT_PATHS))
def test_seed_reaches_goal_on_report_paths_ideal(path):
    run = run_tracking(named_path(path), 'seed', 'ideal', seed=0, path_name=path)
    assert run.reached
    m = run.metrics
    assert m.final_position_error_m < 0.01
    assert m.final_heading_error_rad < 0.02
    # The deviation of go-to-point is about S_th at each switch (the robot turns 3 cm early).
    assert m.odom_max_deviation_m < 0.035
    assert m.odom_max_deviation_m == pytest.approx(m.max_deviation_m, abs=1e-6)


def test_seed_completes_square_under_realistic_noise():
    run = run_tracking(named_path('square'), 'seed', 'realistic', seed=0, path_name='square')
    assert run.reached                      # the dead zone used to stall the final approach
    assert run.duration_s < 60.0
