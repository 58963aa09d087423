"""Acceptance: a 1 m square goal through `omnifleet launch --sim-serial` with 1 % corrupted frames each
way succeeds with the same accuracy as through `omnifleet launch --sim` (mock_bridge).

Both runs use the same plant (noise profile 'realistic', seed 0) and the same navigate_server following
wheel odometry (``--localization odom``: the bridge's own output, so the comparison is of the bridges);
the accuracy is the robot's true final pose (ground_truth) against the goal's last waypoint and its
true track against the square (omnifleet_core.tracking.truth_figures). Each run is
omnifleet_ros.goal_run's, as in bench/sim_serial_tracking.py (the report's 2 m square). The serial
run also shows, on the bridge's diagnostics, that frames were corrupted and dropped by the decoder.
(The fused localization over --sim-serial with faults is exercised by test_launch_sim_serial.py.)
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import pytest

rclpy = pytest.importorskip('rclpy')

from omnifleet_core.fleet.scenario import write_open_floor_scenario  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.tracking import truth_figures  # noqa: E402
from omnifleet_ros.goal_run import navigate_goal_yaml, run_goal_on_launch  # noqa: E402

# robot1 starts at (0.25, 0.25, 0) on an open floor (the square would cross the warehouse's racks);
# a 1 m square from there, back to the start (bench/sim_serial_tracking.py drives the report's 2 m one).
X0, Y0 = 0.25, 0.25
CORNERS = [Pose2D(X0, Y0), Pose2D(X0 + 1, Y0), Pose2D(X0 + 1, Y0 + 1), Pose2D(X0, Y0 + 1), Pose2D(X0, Y0)]
SQUARE = navigate_goal_yaml(CORNERS[1:], 0.2, 'tracker')


def _run(mode: list[str], scenario):
    return run_goal_on_launch(mode, scenario, SQUARE, noise='realistic', seed=0)


@pytest.mark.timeout(600)
def test_square_through_sim_serial_matches_mock_bridge(tmp_path):
    scenario = write_open_floor_scenario(tmp_path, {'robot1': Pose2D(X0, Y0, 0.0)})
    # The two runs at once (each its own DDS domain, launcher and rclpy context): the test takes the
    # time of one square, not two.
    with ThreadPoolExecutor(max_workers=2) as pool:
        serial_run = pool.submit(_run, ['--sim-serial', '--serial-faults', 'corrupt=0.01'], scenario)
        mock_run = pool.submit(_run, ['--sim'], scenario)
        serial, mock = serial_run.result(), mock_run.result()
    assert serial.code == 0, f'square through --sim-serial failed:\n{serial.out}\n{serial.log}'
    assert mock.code == 0, f'square through --sim failed:\n{mock.out}\n{mock.log}'
    diag = serial.diag
    # The MCU saw corrupted commands and the host corrupted states; none was acted on (the fault tests
    # over the pty check that frame by frame), and the link stayed up.
    assert int(diag['frames_bad']) >= 5 and int(diag['mcu_bad_frames']) >= 2, diag
    assert int(diag['mcu_reboots']) == 0 and diag['state'] == 'ok', diag
    s_fig = truth_figures(serial.track, serial.stamps_s, CORNERS)
    m_fig = truth_figures(mock.track, mock.stamps_s, CORNERS)
    print(f'\nsquare via --sim-serial (1 % corruption; host dropped {diag["frames_bad"]} bad frames, '
          f'MCU {diag["mcu_bad_frames"]}): final position error {s_fig.final_position_error_m * 1000:.1f} mm, '
          f'heading {math.degrees(s_fig.final_heading_error_rad):.2f} deg, {s_fig.moving_s:.1f} s; via --sim '
          f'(mock_bridge): {m_fig.final_position_error_m * 1000:.1f} mm, '
          f'{math.degrees(m_fig.final_heading_error_rad):.2f} deg, {m_fig.moving_s:.1f} s; farthest off the '
          f'square on truth {s_fig.max_deviation_m * 1000:.1f} / {m_fig.max_deviation_m * 1000:.1f} mm, '
          f'RMSE {s_fig.rmse_m * 1000:.1f} / {m_fig.rmse_m * 1000:.1f} mm')
    # On ground truth, each run on its own: the robot drove the square and ended at its goal, within
    # what wheel odometry alone allows (about 1.5 % of the 4 m; the offline loop on the same plant
    # seeds ends 28-58 mm off), and its heading within 1 deg; a bridge that drops or distorts
    # commands, or a bridge odometry that turns wrongly, ends far outside.
    for name, run, fig in (('--sim-serial', serial, s_fig), ('--sim', mock, m_fig)):
        assert len(run.track) > 100, (name, len(run.track))
        assert fig.max_deviation_m < 0.08, (name, fig, run.log)
        assert fig.final_position_error_m < 0.08 and fig.final_heading_error_rad < math.radians(1.0), \
            (name, fig)
    # Same accuracy: the same plant and odometry; allow 1 cm / 1 deg of difference.
    assert s_fig.final_position_error_m <= m_fig.final_position_error_m + 0.01, (s_fig, m_fig)
    assert s_fig.final_heading_error_rad <= m_fig.final_heading_error_rad + math.radians(1.0), (s_fig, m_fig)
    # The time on ground truth is not part of the criterion (it varies with the machine's load); only a
    # sanity bound.
    assert s_fig.moving_s < m_fig.moving_s * 2.0 + 5.0, (s_fig, m_fig)
