"""`omnifleet calibrate --robot NS`: the calibration pattern over ROS, against mock_bridge."""
from __future__ import annotations

import pytest
import yaml

from omnifleet_core.geometry import Pose2D
from omnifleet_core.sim import FleetPlant
from omnifleet_ros.testing import Process, node_command, omnifleet_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(240)


def test_calibrate_a_running_robot_over_ros(tmp_path):
    domain = unique_domain_id()
    env = ros_env(domain)
    seed = 5
    bridge = Process(node_command('mock_bridge', '-r', '__ns:=/robot1', '-p', 'noise_profile:=realistic',
                                  '-p', f'seed:={seed}', '-p', 'initial_poses:=[0.25, 0.25, 0.0]'),
                     env, 'mock_bridge')
    out = tmp_path / 'robot1.yaml'
    try:
        bridge.wait_for_line(r': ready', 60)
        with Process(omnifleet_command('calibrate', '--robot', '/robot1', '--repeats', '1',
                                       '--out', str(out)), env, 'calibrate') as cal:
            assert cal.wait(180) == 0, cal.output_tail()
        rec = yaml.safe_load(out.read_text())
        # mock_bridge's robot is the plant of that seed: its true radii.
        truth = FleetPlant([Pose2D(0.25, 0.25, 0.0)], 'realistic', seed=seed).wheel_radius_m[0]
        for est, true in zip(rec['wheel_radius_m'], truth):
            assert est == pytest.approx(true, rel=1e-3)
        assert rec['fiducials_used'] > 100
        assert rec['gyro_bias_sigma_rad_s'] < 3e-4
    finally:
        bridge.stop()
        print(bridge.output_tail(20))
