"""Bursts of goals: a hundred goals sent at once to one action server, from one client, are each
answered (accepted, or rejected with its own reason), and every node is alive afterwards.

Before: rclpy's default service QoS keeps the last 10 requests and responses, so with more than 10
goals in flight some were never answered and their clients waited for ever (seen by the goal fuzzer
with 15 in flight); rejection reasons went out on a depth-10 topic and were lost in bursts too.
"""
from __future__ import annotations

import pytest
from omnifleet_interfaces.action import FleetMove, NavigateWaypoints
from omnifleet_interfaces.msg import Waypoint

from omnifleet_ros.testing import unique_domain_id
from goal_probe import GoalProbe, dead_nodes, free_port, launch_fleet

pytestmark = pytest.mark.timeout(300)
BURST = 100


@pytest.fixture(scope='module')
def fleet():
    domain = unique_domain_id()
    launcher, pids = launch_fleet(domain, free_port())
    probe = GoalProbe(domain)
    try:
        probe.wait_ready()
        yield probe, launcher, pids
    finally:
        probe.close()
        launcher.stop(timeout_s=10)


def test_a_hundred_navigate_goals_at_once_are_each_answered(fleet):
    probe, launcher, pids = fleet
    # Distinct goals, so that each rejection's reason is matched to its own goal.
    bad = [NavigateWaypoints.Goal(waypoints=[Waypoint(x=2000.0 + i, y=0.25)]) for i in range(BURST)]
    answers = probe.answer_all('/robot1/navigate_waypoints', bad, timeout_s=60.0)
    assert [a.accepted for a in answers] == [False] * BURST
    assert all(a.reason == f'waypoints[0].x: {2000 + i:g} m is outside the workspace (-1000..1000 m)'
               for i, a in enumerate(answers)), [a.reason for a in answers[:3]]
    # Goals the server can take (its own cell; each preempts the one before): each answered; under
    # the burst a goal may find the robot's pose stale (the process is busy with goals), and then it
    # is rejected with that reason, never left unanswered.
    good = [NavigateWaypoints.Goal(waypoints=[Waypoint(x=0.25, y=0.25, theta=1e-4 * i)])
            for i in range(BURST)]
    answers = probe.answer_all('/robot1/navigate_waypoints', good, timeout_s=60.0)
    assert any(a.accepted for a in answers)
    assert {a.reason for a in answers if not a.accepted} <= {
        'no pose for robot1 in the last 0.5 s: is its bridge running?'}
    # And the server still serves one goal at a time as before.
    assert probe.answer('/robot1/navigate_waypoints', good[0]).accepted
    assert not dead_nodes(launcher, pids), dead_nodes(launcher, pids)


def test_a_hundred_fleet_goals_at_once_are_each_answered(fleet):
    probe, launcher, pids = fleet
    goals = [FleetMove.Goal(robots=[f'robot{10 + i}'], goals=[Waypoint(x=0.25, y=0.25)])
             for i in range(BURST)]
    answers = probe.answer_all('/fleet/move', goals, timeout_s=60.0)
    assert [a.accepted for a in answers] == [False] * BURST
    assert all(a.reason.startswith(f"robots[0]: unknown robot 'robot{10 + i}'")
               for i, a in enumerate(answers)), [a.reason for a in answers[:3]]
    assert not dead_nodes(launcher, pids), dead_nodes(launcher, pids)
