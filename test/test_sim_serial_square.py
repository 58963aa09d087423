"""Acceptance: a 1 m square goal through serial_bridge + the simulated STM32 with 1 % corrupted frames
each way succeeds with the same accuracy as through mock_bridge.

Both runs use the same plant (noise profile 'realistic', same seed) and the same navigate_server; the
accuracy is the robot's true final pose (simulator ground truth) against the goal's last waypoint.
"""
from __future__ import annotations

import math
import time

import pytest

rclpy = pytest.importorskip('rclpy')
from nav_msgs.msg import Odometry  # noqa: E402

from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.sim.mcu import LinkFaults, SimulatedMcu  # noqa: E402
from omnifleet_core.sim.plant import Plant  # noqa: E402
from omnifleet_ros.testing import Process, node_command, omnifleet_command, ros_env, unique_domain_id  # noqa: E402

SQUARE = ('{waypoints: [{x: 1.0, y: 0.0, theta: 0.0}, {x: 1.0, y: 1.0, theta: 0.0}, '
          '{x: 0.0, y: 1.0, theta: 0.0}, {x: 0.0, y: 0.0, theta: 0.0}], max_speed_mps: 0.2}')
GOAL_END = Pose2D(0.0, 0.0, 0.0)
SEED = 3


def _send_square(env) -> tuple[int, str, float]:
    start = time.monotonic()
    with Process(omnifleet_command('send-goal', '/robot1/navigate_waypoints',
                                   'omnifleet_interfaces/action/NavigateWaypoints', SQUARE,
                                   '--server-timeout', '30', '--timeout', '120'),
                 env=env, name='send-goal') as goal:
        code = goal.wait(timeout_s=150)
        return code, goal.output_tail(), time.monotonic() - start


def _error(pose: Pose2D) -> tuple[float, float]:
    dth = (pose.theta - GOAL_END.theta + math.pi) % (2 * math.pi) - math.pi
    return pose.distance_to(GOAL_END), abs(dth)


def _run_serial(tmp_path, domain: int):
    env = ros_env(domain)
    plant = Plant(Pose2D(), 'realistic', seed=SEED)
    faults = LinkFaults(corrupt=0.01, drop=0.0)
    mcu = SimulatedMcu(plant, faults, seed=SEED, link_path=str(tmp_path / 'robot1.tty')).start()
    try:
        with Process(node_command('serial_bridge', '-r', '__ns:=/robot1', '-p', f'port:={mcu.port}'),
                     env=env, name='serial_bridge') as bridge, \
                Process(node_command('navigate_server', '-r', '__ns:=/robot1'), env=env,
                        name='navigate_server') as nav:
            bridge.wait_for_line('serial_bridge: ready', 60)
            nav.wait_for_line('ready', 60)
            code, out, duration = _send_square(env)
            time.sleep(0.3)
            truth = plant.true_pose()
            corrupted = mcu.stats.frames_in_corrupted + mcu.stats.frames_out_corrupted
            forged = [c for c in mcu.applied if (c.seq, c.targets_counts_s, c.enable, c.brake, c.latch)
                      not in mcu.genuine]
            return code, out, truth, duration, corrupted, forged, bridge.output_tail()
    finally:
        mcu.stop()


def _run_mock(domain: int):
    env = ros_env(domain)
    with Process(node_command('mock_bridge', '-r', '__ns:=/robot1', '-p', 'noise_profile:=realistic',
                              '-p', f'seed:={SEED}'), env=env, name='mock_bridge') as bridge, \
            Process(node_command('navigate_server', '-r', '__ns:=/robot1'), env=env,
                    name='navigate_server') as nav:
        bridge.wait_for_line('ready', 60)
        nav.wait_for_line('ready', 60)
        code, out, duration = _send_square(env)
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = rclpy.create_node('square_truth', context=ctx)
            got: list[Odometry] = []
            node.create_subscription(Odometry, '/robot1/ground_truth', got.append, 10)
            from rclpy.executors import SingleThreadedExecutor
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            end = time.monotonic() + 10
            while not got and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.1)
            assert got, 'no ground_truth from mock_bridge'
            p = got[-1].pose.pose
            truth = Pose2D(p.position.x, p.position.y,
                           2 * math.atan2(p.orientation.z, p.orientation.w))
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
        return code, out, truth, duration


@pytest.mark.timeout(420)
def test_square_through_sim_serial_matches_mock_bridge(tmp_path):
    code, out, truth, duration, corrupted, forged, bridge_log = _run_serial(tmp_path, unique_domain_id())
    assert code == 0, f'square through serial_bridge failed:\n{out}\n--- bridge:\n{bridge_log}'
    assert corrupted >= 5, f'only {corrupted} frames were corrupted: the test did not exercise the faults'
    assert not forged, f'{len(forged)} corrupted commands were applied'
    serial_pos, serial_yaw = _error(truth)

    mcode, mout, mtruth, mduration = _run_mock(unique_domain_id())
    assert mcode == 0, f'square through mock_bridge failed:\n{mout}'
    mock_pos, mock_yaw = _error(mtruth)
    print(f'\nsquare via serial_bridge (1 % corruption, {corrupted} frames corrupted): final position error '
          f'{serial_pos * 1000:.1f} mm, heading {math.degrees(serial_yaw):.2f} deg, {duration:.1f} s; '
          f'via mock_bridge: {mock_pos * 1000:.1f} mm, {math.degrees(mock_yaw):.2f} deg, {mduration:.1f} s')
    # Same accuracy: odometry drift of the same plant dominates both; allow 1 cm / 1 deg of difference.
    assert serial_pos <= mock_pos + 0.01, (serial_pos, mock_pos)
    assert serial_yaw <= mock_yaw + math.radians(1.0), (serial_yaw, mock_yaw)
    assert serial_pos < 0.08
    assert duration < mduration * 1.3 + 2.0, (duration, mduration)
