"""A fleet planner that has never heard a robot never calls it idle, also when its first tick comes
late (a node busy starting on a loaded machine): the tick then keeps the last verdict for a short
grace, so that silence it did not listen to says nothing, but a robot never heard has no verdict
yet. Published idle there, it drew goals that the planner refused with 'no pose received yet'
(test_dashboard_fleet failed so under the suite's load). The planner runs in this process, its
robot never started; its tick is called by hand after the start-up gap."""
from __future__ import annotations

import time

import pytest
import rclpy

from omnifleet_core.fleet.liveness import NEVER_HEARD
from omnifleet_core.fleet.modes import Mode
from omnifleet_ros.testing import unique_domain_id

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def planner():
    from omnifleet_ros.fleet_planner import FleetPlanner
    rclpy.init(args=['--ros-args', '-p', 'robots:=[robot1, robot2]'], domain_id=unique_domain_id())
    node = FleetPlanner()
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown()


@pytest.mark.parametrize('first_tick_after_s', [0.1, 2.0])
def test_a_robot_never_heard_stays_unresponsive_at_the_first_tick(planner, first_tick_after_s):
    planner._last_tick = time.monotonic() - first_tick_after_s
    planner._tick()
    for name in ('robot1', 'robot2'):
        mode = planner.modes.get(name)
        assert mode.mode is Mode.UNRESPONSIVE and mode.detail == NEVER_HEARD, mode
    assert planner._unresponsive() == {'robot1': NEVER_HEARD, 'robot2': NEVER_HEARD}
