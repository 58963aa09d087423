"""Acceptance: a 1 m square goal through `omnifleet launch --sim-serial` with 1 % corrupted frames each
way succeeds with the same accuracy as through `omnifleet launch --sim` (mock_bridge).

Both runs use the same plant (noise profile 'realistic', seed 0) and the same navigate_server following
wheel odometry (``--localization odom``: the bridge's own output, so the comparison is of the bridges);
the accuracy is the robot's true final pose (ground_truth) against the goal's last waypoint. The serial
run also shows, on the bridge's diagnostics, that frames were corrupted and dropped by the decoder.
(The fused localization over --sim-serial with faults is exercised by test_launch_sim_serial.py.)
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402

from omnifleet_core.fleet.scenario import write_open_floor_scenario  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_ros.conversions import odometry_to_pose  # noqa: E402
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id  # noqa: E402

# robot1 starts at (0.25, 0.25, 0) on an open floor (the square would cross the warehouse's racks);
# a 1 m square from there, back to the start.
X0, Y0 = 0.25, 0.25
SQUARE = ('{waypoints: ['
          f'{{x: {X0 + 1}, y: {Y0}, theta: 0.0}}, {{x: {X0 + 1}, y: {Y0 + 1}, theta: 0.0}}, '
          f'{{x: {X0}, y: {Y0 + 1}, theta: 0.0}}, {{x: {X0}, y: {Y0}, theta: 0.0}}'
          '], max_speed_mps: 0.2}')
GOAL_END = Pose2D(X0, Y0, 0.0)


def _run(mode: list[str], scenario) -> dict:
    domain = unique_domain_id()
    env = ros_env(domain)
    launcher = Process(omnifleet_command('launch', *mode, '--scenario', str(scenario), '--noise',
                                         'realistic', '--seed', '0', '--localization', 'odom'), env, 'launch')
    ctx = rclpy.Context()
    try:
        launcher.wait_for_line(r'\[launch\] ready: 1 simulated robot', 120)
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node('square_probe', context=ctx)
        truth: list[Pose2D] = []
        diags: list[dict] = []
        node.create_subscription(Odometry, '/robot1/ground_truth', lambda m: truth.append(odometry_to_pose(m)), 10)
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: diags.extend({kv.key: kv.value for kv in s.values}
                                                        for s in m.status
                                                        if s.name == 'robot1/serial_bridge: link'), 10)
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        start = time.monotonic()
        with Process(omnifleet_command('send-goal', '/robot1/navigate_waypoints',
                                       'omnifleet_interfaces/action/NavigateWaypoints', SQUARE,
                                       '--server-timeout', '30', '--timeout', '120'),
                     env, 'send-goal') as goal:
            while goal.proc.poll() is None and time.monotonic() - start < 150:
                executor.spin_once(timeout_sec=0.05)
            code = goal.wait(10)
            duration = time.monotonic() - start
            out = goal.output_tail()
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
        return {'code': code, 'out': out, 'truth': truth[-1] if truth else None, 'track': truth,
                'duration': duration,
                'diag': diags[-1] if diags else {}, 'log': launcher.output_tail(40)}
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)
        launcher.stop(timeout_s=10)


def _off_square(track: list[Pose2D]) -> float:
    """The farthest the true track came from the square's four sides [m]."""
    corners = [(X0, Y0), (X0 + 1, Y0), (X0 + 1, Y0 + 1), (X0, Y0 + 1), (X0, Y0)]

    def to_side(p, a, b):
        ax, ay = b[0] - a[0], b[1] - a[1]
        u = max(0.0, min(1.0, ((p.x - a[0]) * ax + (p.y - a[1]) * ay) / (ax * ax + ay * ay)))
        return math.hypot(p.x - a[0] - u * ax, p.y - a[1] - u * ay)
    return max(min(to_side(p, corners[i], corners[i + 1]) for i in range(4)) for p in track)


def _error(pose: Pose2D) -> tuple[float, float]:
    dth = (pose.theta - GOAL_END.theta + math.pi) % (2 * math.pi) - math.pi
    return pose.distance_to(GOAL_END), abs(dth)


@pytest.mark.timeout(600)
def test_square_through_sim_serial_matches_mock_bridge(tmp_path):
    scenario = write_open_floor_scenario(tmp_path, {'robot1': Pose2D(X0, Y0, 0.0)})
    # The two runs at once (each its own DDS domain, launcher and rclpy context): the test takes the
    # time of one square, not two.
    with ThreadPoolExecutor(max_workers=2) as pool:
        serial_run = pool.submit(_run, ['--sim-serial', '--serial-faults', 'corrupt=0.01'], scenario)
        mock_run = pool.submit(_run, ['--sim'], scenario)
        serial, mock = serial_run.result(), mock_run.result()
    assert serial['code'] == 0, f'square through --sim-serial failed:\n{serial["out"]}\n{serial["log"]}'
    assert serial['truth'] is not None, 'no ground_truth from sim_mcu'
    diag = serial['diag']
    # The MCU saw corrupted commands and the host corrupted states; none was acted on (the fault tests
    # over the pty check that frame by frame), and the link stayed up.
    assert int(diag['frames_bad']) >= 5 and int(diag['mcu_bad_frames']) >= 2, diag
    assert int(diag['mcu_reboots']) == 0 and diag['state'] == 'ok', diag
    serial_pos, serial_yaw = _error(serial['truth'])

    assert mock['code'] == 0, f'square through --sim failed:\n{mock["out"]}\n{mock["log"]}'
    mock_pos, mock_yaw = _error(mock['truth'])
    print(f'\nsquare via --sim-serial (1 % corruption; host dropped {diag["frames_bad"]} bad frames, '
          f'MCU {diag["mcu_bad_frames"]}): final position error {serial_pos * 1000:.1f} mm, heading '
          f'{math.degrees(serial_yaw):.2f} deg, {serial["duration"]:.1f} s; via --sim (mock_bridge): '
          f'{mock_pos * 1000:.1f} mm, {math.degrees(mock_yaw):.2f} deg, {mock["duration"]:.1f} s; '
          f'farthest off the square on truth {_off_square(serial["track"]) * 1000:.1f} / '
          f'{_off_square(mock["track"]) * 1000:.1f} mm')
    # On ground truth, each run on its own: the robot drove the square and ended at its goal, within
    # what wheel odometry alone allows (about 1.5 % of the 4 m; the offline loop on the same plant
    # seeds ends 28-58 mm off), and its heading within 1 deg; a bridge that drops or distorts
    # commands, or a bridge odometry that turns wrongly, ends far outside.
    for name, run in (('--sim-serial', serial), ('--sim', mock)):
        pos, yaw = _error(run['truth'])
        off = _off_square(run['track'])
        assert len(run['track']) > 100 and off < 0.08, (name, off)
        assert pos < 0.08 and yaw < math.radians(1.0), (name, pos, math.degrees(yaw))
    # Same accuracy: the same plant and odometry; allow 1 cm / 1 deg of difference.
    assert serial_pos <= mock_pos + 0.01, (serial_pos, mock_pos)
    assert serial_yaw <= mock_yaw + math.radians(1.0), (serial_yaw, mock_yaw)
    # Duration is not part of the criterion (it varies with the machine's load); only a sanity bound.
    assert serial['duration'] < mock['duration'] * 2.0 + 5.0, (serial['duration'], mock['duration'])
