"""A docked pair in the fleet, over real DDS: `omnifleet launch --sim` (realistic noise, fused
localization, fleet planner, dock coordinator) with three robots on the default warehouse map.

robot2 docks to robot1 laterally; while latched, neither member takes goals of its own (its navigate
server and /fleet/move say why), and /fleet/move plans the pair as one agent with the cells it covers:
the pair carries down its aisle while robot3 crosses that aisle elsewhere, and its next carry is
merged into the plan while robot3 moves. After the undock, each
member's fused pose (localization/pose) agrees with the simulator's ground truth, and both are
single agents of the fleet again. Ground truth is the simulator's /<robot>/ground_truth. Throughout, a
CommanderWatch fails on two nodes driving one robot's cmd_vel at once (omnifleet_ros.commander_watch).
"""
from __future__ import annotations

import math
import time

import pytest
import yaml
from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import Dock, FleetMove, NavigateWaypoints, Undock
from omnifleet_interfaces.msg import GoalRejection, Waypoint

from omnifleet_core.docking import DockGeometry, DockMode
from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.geometry import Pose2D
from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id
from omnifleet_ros.commander_watch import CommanderWatch
from fleet_client import FleetClient

# The tests are one story on one launched fleet (docked, carried, merged, undocked): a re-run of one
# would start from where the story went on, not from its own start, and fail for that (CI once showed
# 'no docked pair' on a re-run, the first failure lost), so none is re-run.
pytestmark = [pytest.mark.timeout(600), pytest.mark.flaky(reruns=0)]
DEG = math.pi / 180
ROBOTS = ['robot1', 'robot2', 'robot3']
PAIR = 'robot1_robot2'
# robot1 stands in the aisle of row 4 facing -y, so robot2 (docking on its +y side) ends on its +x
# side: the pair's long axis runs along the aisle.
STARTS = {'robot1': (2.75, 2.25, -math.pi / 2), 'robot2': (3.75, 2.25, -math.pi / 2),
          'robot3': (0.25, 1.25, 0.0)}


class PairClient(FleetClient):
    """FleetClient plus docking, navigate clients, fused poses and every rejection topic."""

    def __init__(self, domain_id: int):
        super().__init__(domain_id, ROBOTS)
        from rclpy.action import ActionClient
        self.dock = ActionClient(self.node, Dock, '/fleet/dock')
        self.undock = ActionClient(self.node, Undock, '/fleet/undock')
        self.nav = {r: ActionClient(self.node, NavigateWaypoints, f'/{r}/navigate_waypoints')
                    for r in ROBOTS}
        self.fused: dict[str, list[tuple[int, Pose2D]]] = {r: [] for r in ROBOTS}
        self.truth_log: dict[str, list[tuple[int, Pose2D]]] = {r: [] for r in ROBOTS}
        self.nav_rejections: list[GoalRejection] = []
        for r in ROBOTS:
            self.node.create_subscription(Odometry, f'/{r}/localization/pose',
                                          lambda m, r=r: self._log(self.fused[r], m), 50)
            self.node.create_subscription(Odometry, f'/{r}/ground_truth',
                                          lambda m, r=r: self._log(self.truth_log[r], m), 50)
            self.node.create_subscription(GoalRejection, f'/{r}/navigate_waypoints/rejections',
                                          self.nav_rejections.append, 10)
        self.commanders = CommanderWatch(self.node, ROBOTS)

    @staticmethod
    def _log(log: list, msg: Odometry) -> None:
        log.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                    odometry_to_pose(msg)))
        del log[:-2000]

    def send_and_wait(self, client, goal, timeout_s: float):
        self.spin_while_not(client.server_is_ready, 30, f'{client._action_name} not available')
        handle = self.spin_until(client.send_goal_async(goal), 20.0)
        if not handle.accepted:
            return handle, None
        return handle, self.spin_until(handle.get_result_async(), timeout_s)

    def rejection(self, log: list, goal, timeout_s: float = 3.0) -> str:
        from omnifleet_ros.msg_yaml import goal_fingerprint
        digest = goal_fingerprint(goal)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for r in log:
                if r.goal_sha256 == digest:
                    return r.reason
            self.executor.spin_once(timeout_sec=0.05)
        raise TimeoutError('no rejection reason published for the goal')

    def fused_vs_truth(self, robot: str) -> tuple[float, float]:
        """(position [m], heading [rad]) error of the latest fused pose against the ground truth of
        the same simulator step (both are stamped on the bridge's plant clock)."""
        truth = dict(self.truth_log[robot])
        for stamp, pose in reversed(self.fused[robot]):
            if stamp in truth:
                t = truth[stamp]
                return (math.hypot(pose.x - t.x, pose.y - t.y),
                        abs(math.remainder(pose.theta - t.theta, 2 * math.pi)))
        raise AssertionError(f'{robot}: no fused pose with a ground-truth sample of the same stamp')


def fleet_goal(goals: dict[str, tuple[float, float, float]]) -> FleetMove.Goal:
    goal = FleetMove.Goal()
    goal.robots = list(goals)
    goal.goals = [Waypoint(x=x, y=y, theta=t) for x, y, t in goals.values()]
    return goal


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    domain = unique_domain_id()
    scenario = tmp_path_factory.mktemp('pair') / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({
        'map': str(DEFAULT_MAP), 'cell_size_m': 0.5,
        'robots': [{'name': n, 'start': {'x': x, 'y': y, 'theta': t}} for n, (x, y, t) in STARTS.items()]}))
    launcher = Process(omnifleet_command('launch', '--sim', '--scenario', str(scenario),
                                         '--noise', 'realistic', '--seed', '1'),
                       ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 180)
        client = PairClient(domain)
        client.wait_ready()
        yield client
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(150))


def test_dock_then_latched_members_take_no_goals_of_their_own(fleet):
    handle, response = fleet.send_and_wait(fleet.dock, Dock.Goal(robot_a='robot1', robot_b='robot2',
                                                                 mode=Dock.Goal.MODE_LATERAL), 240)
    assert handle.accepted
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    assert response.result.coupled_name == PAIR
    fleet.spin_for(1.0)
    # Judged on ground truth, not on the result: robot2 is at its docked pose beside robot1 (lateral
    # within the goal's 2 mm, heading within the latch's 1 deg, contact within a bridge step).
    e = DockGeometry(DockMode.LATERAL).errors_from_poses(fleet.truth['robot1'], fleet.truth['robot2'])
    assert abs(e.misalignment_m) <= 0.002 and abs(e.heading_rad) <= 1.0 * DEG, e
    assert abs(e.gap_m) <= 0.005, e
    # Both members' own servers refuse (robot1 carries no latch: it learns it from /fleet/couplings).
    for r in ('robot1', 'robot2'):
        p = STARTS[r]
        goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=p[0], y=p[1] + 0.1, theta=p[2])])
        handle, _ = fleet.send_and_wait(fleet.nav[r], goal, 5)
        assert not handle.accepted, r
        assert 'latched' in fleet.rejection(fleet.nav_rejections, goal), r
    # The fleet: a member alone is refused with the pair's name.
    goal = fleet_goal({'robot1': (0.25, 2.25, 0.0)})
    handle, _ = fleet.send_and_wait(fleet.client, goal, 5)
    assert not handle.accepted
    reason = fleet.rejection(fleet.rejections, goal)
    assert 'robot1' in reason and PAIR in reason, reason
    # A single robot sent into a cell the standing pair covers is refused too.
    goal = fleet_goal({'robot3': (3.25, 2.25, 0.0)})
    handle, _ = fleet.send_and_wait(fleet.client, goal, 5)
    assert not handle.accepted
    assert PAIR in fleet.rejection(fleet.rejections, goal)
    # Staging (robot2's navigate server), the fine stage and the latch (the dock coordinator): one
    # commander at a time.
    assert set(fleet.commanders.movers('robot2')) == {'/navigate_server_0', '/dock_coordinator'}
    fleet.commanders.check()


def test_fleet_moves_the_pair_as_one_agent_and_robot3_around_it(fleet):
    fleet.reset_gap()
    # The pair down its aisle (row 4, 3 m); robot3 from row 2 to row 6 across row 4 at column 0,
    # outside the pair's way (row 4, columns 4-12).
    goal = fleet_goal({PAIR: (5.75, 2.25, -math.pi / 2), 'robot3': (0.25, 3.25, 0.0)})
    handle, response = fleet.send_and_wait(fleet.client, goal, 240)
    assert handle.accepted, fleet.rejection(fleet.rejections, goal)
    r = response.result
    assert response.status == GoalStatus.STATUS_SUCCEEDED and r.error_code == 0, r.error_msg
    names = {o.name: o for o in r.outcomes}
    assert set(names) == {PAIR, 'robot3'}
    # The pair's reference point (midway between the members' true centres) is at its goal.
    truths = fleet.fresh_truth()
    t1, t2 = truths['robot1'], truths['robot2']
    mid = ((t1.x + t2.x) / 2, (t1.y + t2.y) / 2)
    assert math.hypot(mid[0] - 5.75, mid[1] - 2.25) < 0.08, mid
    assert math.hypot(t1.x - t2.x, t1.y - t2.y) == pytest.approx(0.30, abs=0.01)
    # robot3 never neared the pair: on ground truth it kept more than a cell (0.5 m, less 5 cm of
    # tracking) from each member, centre to centre (the latched members are 0.30 m apart, which
    # says nothing of robot3).
    gaps = {m: fleet.min_gap_between('robot3', m) for m in ('robot1', 'robot2')}
    assert all(math.isfinite(g) for g in gaps.values()), gaps
    assert min(gaps.values()) > 0.45, gaps
    fleet.commanders.check()


def test_the_pairs_goal_is_merged_while_robot3_moves(fleet):
    """robot3 leaves for row 12 (a long way, below row 4); while it moves, the pair's next carry down
    row 4 (1.5 m on, to x 7.25 m) is accepted, merged into the plan around robot3's path
    (omnifleet_core.fleet.merge with footprints), and arrives; robot3 moves on (the next test)."""
    fleet.reset_gap()
    handle3 = fleet.spin_until(fleet.client.send_goal_async(fleet_goal({'robot3': (6.25, 6.25, 0.0)})),
                               20.0)
    assert handle3.accepted
    fleet.robot3_result = handle3.get_result_async()
    start3 = fleet.fresh_truth()['robot3']
    fleet.spin_while_not(lambda: math.hypot(fleet.truth['robot3'].x - start3.x,
                                            fleet.truth['robot3'].y - start3.y) > 0.2,
                         30, 'robot3 did not start moving')
    goal = fleet_goal({PAIR: (7.25, 2.25, -math.pi / 2)})
    handle, response = fleet.send_and_wait(fleet.client, goal, 240)
    assert handle.accepted, fleet.rejection(fleet.rejections, goal)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    assert not fleet.robot3_result.done(), 'robot3 arrived first: the pair\'s goal was not merged'
    truths = fleet.fresh_truth()
    t1, t2 = truths['robot1'], truths['robot2']
    mid = ((t1.x + t2.x) / 2, (t1.y + t2.y) / 2)
    assert math.hypot(mid[0] - 7.25, mid[1] - 2.25) < 0.08, mid
    fleet.commanders.check()


def test_after_undock_fused_poses_agree_with_the_truth_and_members_are_agents_again(fleet):
    # robot3 still moves (far from the pair, the previous test's goal) through the undock and the
    # members' next goal: the pair leaves the running plan (FleetExecution.retire) as it undocks, and
    # the members' goal is merged into that plan.
    result3 = fleet.robot3_result
    handle, response = fleet.send_and_wait(fleet.undock, Undock.Goal(coupled_name=PAIR,
                                                                     separation_m=0.15), 120)
    assert handle.accepted
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    fleet.spin_for(1.0)
    # The members moved 4.5 m latched (and robot2 0.15 m away): their fused poses stay on the truth.
    # Before the fix the filters followed each member's own wheels, which slip against the latch,
    # and robot1's heading turned 30 deg in the demo's 4 m carry. Bound: the fused pose's accuracy
    # after a few metres of single-robot driving (bench/RESULTS.md, localization: a few cm; the
    # members crossed codes of row 4 on the way), with margin for the shared machine's lag.
    for r in ('robot1', 'robot2'):
        pos, yaw = fleet.fused_vs_truth(r)
        print(f'{r}: fused pose vs truth after the carry: {pos * 1000:.1f} mm, '
              f'{math.degrees(yaw):.2f} deg')
        assert pos < 0.03 and yaw < 1.5 * DEG, (r, pos, math.degrees(yaw))
    # Both are single agents again: the fleet moves them apart along the aisle.
    goal = fleet_goal({'robot1': (4.25, 2.25, -math.pi / 2), 'robot2': (7.25, 2.25, -math.pi / 2)})
    assert not result3.done(), 'robot3 arrived before the members\' goal: it is not merged'
    handle, response = fleet.send_and_wait(fleet.client, goal, 180)
    assert handle.accepted, fleet.rejection(fleet.rejections, goal)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    r3 = fleet.spin_until(result3, 180)
    assert r3.status == GoalStatus.STATUS_SUCCEEDED, r3.result.error_msg
    truths = fleet.fresh_truth()
    for r, x in (('robot1', 4.25), ('robot2', 7.25)):
        t = truths[r]
        assert math.hypot(t.x - x, t.y - 2.25) < 0.08, (r, t)
    assert math.hypot(truths['robot3'].x - 6.25, truths['robot3'].y - 6.25) < 0.08, truths['robot3']
    # robot3 kept a cell from each member on ground truth since its goal of the previous test.
    gaps = {m: fleet.min_gap_between('robot3', m) for m in ('robot1', 'robot2')}
    assert all(math.isfinite(g) for g in gaps.values()), gaps
    assert min(gaps.values()) > 0.45, gaps
    fleet.commanders.check()
