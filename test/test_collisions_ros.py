"""Collisions are events, over real DDS (issue 12, reproduction 3): with no fleet planner, a direct
navigate goal sends robot2 diagonally through a rack cell of the default warehouse map. The simulator
publishes the collision on /sim/collisions, logs it, and stops robot2 where its footprint touches the
rack (ground truth); it stays there while the navigate server keeps commanding it, the nodes stay up,
and robot2 obeys a goal that backs it off. The launcher counts the collision when it stops, and the
report counts it from the recorded bag. Ground truth is the simulator's /robot2/ground_truth."""
from __future__ import annotations

import math

import pytest
from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import NavigateWaypoints
from omnifleet_interfaces.msg import Collision, Waypoint

from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.planning.grid import load_map
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim.contacts import map_clearance
from omnifleet_ros.collisions import QOS, TOPIC
from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.report import collision_sections
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(180)
R = DEFAULT_ROBOT.footprint_radius_m


class Watcher(RosSession):
    def __init__(self, domain: int):
        super().__init__('collision_test_client', domain, spin_period_s=0.02)
        self.nav = self.action_client(NavigateWaypoints, '/robot2/navigate_waypoints')
        self.collisions: list[Collision] = []
        self.truth = []
        self.truth_stamps = []      # [s] of the simulator's clock, one per self.truth entry
        self.node.create_subscription(Collision, TOPIC, self.collisions.append, QOS)
        self.node.create_subscription(Odometry, '/robot2/ground_truth',
                                      self._on_truth, 50)

    def _on_truth(self, m: Odometry) -> None:
        self.truth.append(odometry_to_pose(m))
        self.truth_stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)

    def goal(self, *points, speed: float = 0.15) -> NavigateWaypoints.Goal:
        return NavigateWaypoints.Goal(waypoints=[Waypoint(x=x, y=y, theta=0.0) for x, y in points],
                                      max_speed_mps=speed, controller='tracker')


@pytest.mark.expected_collisions(r'robot2 ran into blocked cell \(\d, 1\)')
def test_a_robot_sent_through_a_rack_stops_at_it_and_the_collision_is_an_event(tmp_path):
    domain = unique_domain_id()
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '2', '--no-fleet',
                                         '--no-docking', '--noise', 'ideal', '--localization', 'odom',
                                         '--record', str(tmp_path / 'bag')),
                       ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: 2 simulated robot', 120)
        client = Watcher(domain)
        # The recorder finds topics as they appear (every 0.5 s): the collision must not come
        # before it subscribes to /sim/collisions (a fresh-clone run lost it from the bag so).
        client.spin_while_not(lambda: client.nav.server_is_ready() and client.truth
                              and client.node.count_subscribers(TOPIC) >= 2, 30,
                              lambda: f'robot2, or the recorder on {TOPIC}, not visible')
        client.spin_for(1.0)
        start = client.truth[-1]
        assert (start.x, start.y) == pytest.approx((0.75, 0.25))          # cell (1, 0)
        # Diagonally to cell (2, 2), across the rack cells of row 1 (y in [0.5, 1.0]).
        handle = client.spin_until(client.nav.send_goal_async(client.goal((1.25, 1.25))), 20)
        assert handle.accepted
        client.spin_while_not(lambda: client.collisions, 60, 'no collision on /sim/collisions')
        [hit] = client.collisions
        assert hit.kind == Collision.KIND_OBSTACLE and hit.robot == 'robot2' and hit.other == ''
        assert hit.row == 1 and 1 <= hit.col <= 4, hit
        assert hit.y_m == pytest.approx(0.5) and 0.5 <= hit.x_m <= 2.5, hit
        assert 0.02 < hit.relative_speed_mps <= 0.2, hit
        assert 'robot2 ran into blocked cell' in hit.description
        launcher.wait_for_line(r'\[WARN\].*collision: robot2 ran into blocked cell', 10)
        # Ground truth: robot2 stopped with its footprint touching the rack, and stays there while
        # its navigate server keeps driving it toward the goal beyond the rack.
        grid = load_map(DEFAULT_MAP)
        # The samples stamped after the touch (on a loaded machine this client may be seconds
        # behind the simulator: a sample heard after the event can be one from before it).
        touched_s = hit.stamp.sec + hit.stamp.nanosec * 1e-9

        def after_touch():
            return [p for p, t in zip(client.truth, client.truth_stamps) if t > touched_s + 0.1]
        client.spin_while_not(lambda: len(after_touch()) > 50, 30, 'ground truth after the touch')
        held = after_touch()
        gaps = map_clearance(grid, [p.x for p in held], [p.y for p in held], R)
        assert gaps.min() >= -1e-6 and gaps.max() <= 1e-3, (gaps.min(), gaps.max())
        assert max(p.distance_to(held[0]) for p in held) < 1e-4
        assert abs(held[-1].y - (0.5 - R)) < 1e-3, held[-1]
        assert launcher.proc.poll() is None and 'exited with code' not in launcher.output
        # Cancel the goal (unless the server gave up already: a loaded machine stalls its pose for
        # more than its limit now and then). Then a goal that backs robot2 off is obeyed.
        client.spin_until(handle.cancel_goal_async(), 10)
        ended = client.spin_until(handle.get_result_async(), 20).status
        assert ended in (GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED), ended
        back = client.spin_until(client.nav.send_goal_async(client.goal((0.75, 0.25))), 20)
        assert back.accepted
        result = client.spin_until(back.get_result_async(), 60)
        assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.error_msg
        assert client.truth[-1].distance_to(start) < 0.02
        assert len(client.collisions) == 1
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(40))
    assert '[launch] stopping: 1 collision(s) in simulation' in launcher.output
    markdown, found = collision_sections(tmp_path, ['bag'])
    assert [(c['kind'], c['robot'], c['row']) for c in found] == [(Collision.KIND_OBSTACLE, 'robot2', 1)]
    assert '**1 collision(s)**' in '\n'.join(markdown)
