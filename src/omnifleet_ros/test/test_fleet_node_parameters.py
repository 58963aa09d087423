"""The fleet-wide nodes (fleet planner, task dispatcher) refuse a hostile fleet layout at start, with
the parameter and the problem named, and exit non-zero (they read it through omnifleet_ros.params)."""
from __future__ import annotations

import subprocess

import pytest

from omnifleet_ros.testing import node_command, ros_env, unique_domain_id

CASES = [
    (['-p', 'robots:=[robot1]', '-p', 'cell_size_m:=nan'], 'cell_size_m: not a finite number (nan)'),
    (['-p', 'robots:=[robot1]', '-p', 'footprint_radius_m:=1e308'],
     'footprint_radius_m: 1e+308 m is outside the range (0..5 m)'),
    (['-p', 'cell_size_m:=0.5'], "robots: empty; name the fleet's robots"),
]


@pytest.mark.timeout(120)
@pytest.mark.parametrize('node', ['fleet_planner', 'task_dispatcher'])
def test_a_hostile_fleet_layout_is_refused_by_name(node):
    env = ros_env(unique_domain_id())
    for args, reason in CASES:
        done = subprocess.run(node_command(node, *args), env=env, capture_output=True, text=True,
                              timeout=60)
        assert done.returncode != 0, (args, done.stdout[-500:], done.stderr[-500:])
        assert reason in done.stderr + done.stdout, (args, done.stderr[-800:])
        assert 'Traceback' not in done.stderr, done.stderr[-800:]
