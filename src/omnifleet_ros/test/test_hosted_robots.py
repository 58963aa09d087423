"""The robots / initial_poses parameters of the nodes that host many robots (hosted_robots.py): a
node given a bad list says which parameter and why, and exits non-zero before it drives anything."""
from __future__ import annotations

import subprocess

import pytest

from omnifleet_ros.testing import node_command, ros_env, unique_domain_id


@pytest.mark.timeout(120)
@pytest.mark.parametrize('node', ['mock_bridge', 'localization_node'])
def test_initial_poses_of_the_wrong_length_are_refused_by_name(node):
    done = subprocess.run(node_command(node, '-p', 'robots:=[robot1, robot2]',
                                       '-p', 'initial_poses:=[0.25, 0.25, 0.0, 1.25]'),
                          env=ros_env(unique_domain_id()), capture_output=True, text=True, timeout=60)
    assert done.returncode == 1, done.stdout + done.stderr
    assert ('error: initial_poses: need 3 numbers (x, y, theta) per robot, 6 for 2 robots; got 4'
            in done.stderr), done.stderr
    assert ': ready' not in done.stdout
