"""A fleet planner that does not see its robots yet (just started, or restarted mid-mission while the
robots run on: issue 15's fleet-side restart) takes a FleetMove and plans it once it sees them.

The planner starts alone (robots:=[robot1]); its mission status on /diagnostics says it is
discovering robot1. A FleetMove for robot1 sent then is accepted (before, it was rejected: 'robot1
unresponsive: no pose received yet'). Then robot1's nodes start (``omnifleet launch --no-fleet``);
once the planner has robot1's pose and sees its navigate server it logs 'every robot seen', its
status stops saying 'discovering', and the goal succeeds, judged on ground truth.
"""
from __future__ import annotations

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray

from omnifleet_ros.testing import Process, node_command, omnifleet_command, ros_env, unique_domain_id
from fleet_client import FleetClient

pytestmark = pytest.mark.timeout(240)
GOAL = (1.25, 0.25, 0.0)            # cell (2, 0); robot1 starts in (0, 0)


def test_a_goal_sent_before_the_planner_sees_its_robot_is_planned_once_it_does():
    domain = unique_domain_id()
    env = ros_env(domain)
    # (robot1's nodes take 10-17 s to come up under load: the goal may wait 90 s for them.)
    with Process(node_command('fleet_planner', '-p', 'robots:=[robot1]',
                              '-p', 'discovery_wait_s:=90.0'), env, name='fleet_planner') as planner:
        planner.wait_for_line(r'fleet_planner: ready', 60)
        client = FleetClient(domain, ['robot1'])
        statuses: list[tuple[float, str]] = []

        def on_diagnostics(msg: DiagnosticArray) -> None:
            statuses.extend((time.monotonic(), s.message) for s in msg.status
                            if s.name.endswith('fleet_planner: mission'))

        client.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
        try:
            client.wait_for_servers(60)
            client.spin_while_not(lambda: statuses, 20, 'a mission status of the fleet planner')
            assert statuses[-1][1] == 'discovering: robot1 not seen yet', statuses[-1]
            goal = client.goal(['robot1'], [GOAL])
            handle = client.send(goal)
            assert handle.accepted, client.rejection_reason(goal)
            with Process(omnifleet_command('launch', '--sim', '--robots', '1', '--no-fleet',
                                           '--no-docking', '--localization', 'odom', '--noise', 'ideal',
                                           '--no-respawn'), env, name='launch') as launch:
                response = client.result(handle, 120)
                seen = planner.wait_for_line(r'every robot seen .* ([0-9.]+) s after start', 10)
                truth = client.fresh_truth()['robot1']
                robots_said = launch.output_tail(20)
            result = response.result
            if response.status != 4:
                print(f'--- the planner:\n{planner.output_tail(20)}\n--- the robot:\n{robots_said}')
            print(f'the planner saw robot1 {seen.group(1)} s after its start; goal status '
                  f'{response.status}, error {result.error_code} {result.error_msg!r}; robot1 at '
                  f'({truth.x:.3f}, {truth.y:.3f})')
            assert response.status == 4 and result.error_code == 0, result.error_msg   # SUCCEEDED
            assert math.hypot(truth.x - GOAL[0], truth.y - GOAL[1]) < 0.03, truth
            client.spin_while_not(lambda: statuses[-1][1] != 'discovering: robot1 not seen yet', 10,
                                  'a mission status after discovery')
        finally:
            client.close()
