"""One commander per robot, over real DDS (issue 12, reproductions 4 and 5): `omnifleet launch --sim`
with three robots on the default warehouse map; ground truth is the simulator's /<robot>/ground_truth.

4. While /fleet/dock moves robot2 (its fine stage: the dock coordinator publishes /robot2/cmd_vel), a
   user's NavigateWaypoints goal for robot2 and a FleetMove for robot2 or its partner are rejected
   with the reason (robot2 is docking to robot1, with the dock goal's id); a canceled dock gives
   both robots back to the fleet.
5. While a FleetMove moves robot3, a user's direct navigate goal for robot3 and a dock with robot3 are
   rejected with the reason (the fleet goal's id); the FleetMove is not preempted and succeeds on
   ground truth; afterwards robot3 is idle and takes a direct goal again.
Throughout, a CommanderWatch counts the publishers of each robot's cmd_vel and fails on two at once.
"""
from __future__ import annotations

import math

import pytest
import yaml
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import Dock, FleetMove, NavigateWaypoints
from omnifleet_interfaces.msg import RobotModes, Waypoint

from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_ros.robot_modes import MODES_QOS, MODES_TOPIC
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id
from omnifleet_ros.commander_watch import CommanderWatch
from fleet_client import FleetClient

pytestmark = pytest.mark.timeout(300)
ROBOTS = ['robot1', 'robot2', 'robot3']
# robot1 faces -y in the aisle of row 4; robot2 in the next cell on its +y side (world +x) is 5 cm
# from its lateral staging pose, so the dock reaches its fine stage at once. robot3 waits in column 0.
STARTS = {'robot1': (2.75, 2.25, -math.pi / 2), 'robot2': (3.25, 2.25, -math.pi / 2),
          'robot3': (0.25, 1.25, math.pi / 2)}


class CommanderClient(FleetClient):
    def __init__(self, domain_id: int):
        super().__init__(domain_id, ROBOTS)
        self.dock = self.action_client(Dock, '/fleet/dock')
        self.nav = {r: self.action_client(NavigateWaypoints, f'/{r}/navigate_waypoints')
                    for r in ROBOTS}
        self.modes: dict[str, object] = {}
        self.node.create_subscription(
            RobotModes, MODES_TOPIC,
            lambda msg: self.modes.update({m.robot: m for m in msg.robots}), MODES_QOS)
        self.commanders = CommanderWatch(self.node, ROBOTS)

    def mode(self, robot: str) -> str:
        m = self.modes.get(robot)
        return m.mode if m is not None else ''

    def wait_mode(self, robot: str, mode: str, timeout_s: float = 10.0) -> None:
        self.spin_while_not(lambda: self.mode(robot) == mode, timeout_s,
                            lambda: f'{robot} not {mode} (mode {self.mode(robot)!r})')

    def refused(self, client, goal, timeout_s: float = 10.0) -> str:
        """Send ``goal``; assert that it is rejected and return the server's reason."""
        handle = self.spin_until(client.send_goal_async(goal), timeout_s, 'goal response')
        if handle.accepted:
            handle.cancel_goal_async()
            raise AssertionError(f'goal accepted: {goal}')
        return self.rejection_reason(goal, timeout_s)


def nav_goal(x: float, y: float, theta: float) -> NavigateWaypoints.Goal:
    return NavigateWaypoints.Goal(waypoints=[Waypoint(x=x, y=y, theta=theta)], max_speed_mps=0.15)


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    domain = unique_domain_id()
    scenario = tmp_path_factory.mktemp('commander') / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({
        'map': str(DEFAULT_MAP), 'cell_size_m': 0.5,
        'robots': [{'name': n, 'start': {'x': x, 'y': y, 'theta': t}}
                   for n, (x, y, t) in STARTS.items()]}))
    launcher = Process(omnifleet_command('launch', '--sim', '--scenario', str(scenario),
                                         '--noise', 'realistic', '--seed', '2', '--localization', 'odom'),
                       ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 180)
        client = CommanderClient(domain)
        client.wait_ready()
        client.spin_while_not(lambda: all(client.mode(r) == 'idle' for r in ROBOTS), 20,
                              lambda: f'modes of every robot on {MODES_TOPIC}: {client.modes}')
        yield client
        client.commanders.check()
    finally:
        if client is not None:
            client.close()
        code = launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(120))
    assert code == 0


def test_while_docking_a_direct_goal_and_a_fleet_move_for_robot_b_are_rejected(fleet):
    fine = []
    future = fleet.dock.send_goal_async(
        Dock.Goal(robot_a='robot1', robot_b='robot2', mode=Dock.Goal.MODE_LATERAL),
        feedback_callback=lambda f: fine.append(f.feedback.state) if f.feedback.state >= 1 else None)
    handle = fleet.spin_until(future, 20, 'dock goal response')
    assert handle.accepted
    dock_id = bytes(handle.goal_id.uuid).hex()[:8]
    # The fine stage: the dock coordinator itself drives robot2.
    fleet.spin_while_not(lambda: fine and '/dock_coordinator' in fleet.commanders.movers('robot2'),
                         60, 'the dock in its fine stage, driving robot2')
    assert fleet.mode('robot2') == 'docking' and fleet.mode('robot1') == 'docking'
    x, y, t = STARTS['robot2']
    reason = fleet.refused(fleet.nav['robot2'], nav_goal(x + 0.3, y, t))
    assert reason.startswith(f'robot2 is docking to robot1 (dock goal {dock_id})'), reason
    for robot in ('robot2', 'robot1'):
        reason = fleet.refused(fleet.client, fleet.goal([robot], [(0.25, 0.25, 0.0)]))
        assert f'{robot} is docking to' in reason and dock_id in reason, reason
    # Cancel works (always): both robots go back to the fleet.
    assert fleet.spin_until(handle.cancel_goal_async(), 10, 'cancel response').goals_canceling
    response = fleet.result(handle, 30)
    assert response.status == GoalStatus.STATUS_CANCELED, response.result.error_msg
    fleet.wait_mode('robot2', 'idle')
    fleet.wait_mode('robot1', 'idle')
    # robot2's navigate server (staging), then the dock coordinator (the fine stage), never both
    # at once and nobody else: the watch tells the publishers apart.
    assert fleet.commanders.movers('robot2') == ['/dock_coordinator', '/navigate_server_0'], \
        fleet.commanders.movers('robot2')
    assert fleet.commanders.movers('robot1') == [], fleet.commanders.movers('robot1')
    fleet.commanders.check()


def test_a_direct_goal_for_a_robot_the_fleet_moves_is_rejected_and_the_fleet_move_succeeds(fleet):
    goal_xy = (0.25, 3.25)
    move = fleet.goal(['robot3'], [(goal_xy[0], goal_xy[1], math.pi / 2)])
    handle = fleet.send(move)
    assert handle.accepted, fleet.rejection_reason(move, 1)
    fleet_id = bytes(handle.goal_id.uuid).hex()[:8]
    start = STARTS['robot3']
    fleet.spin_while_not(lambda: fleet.mode('robot3') == 'moving' and 'robot3' in fleet.truth and
                         math.hypot(fleet.truth['robot3'].x - start[0],
                                    fleet.truth['robot3'].y - start[1]) > 0.1,
                         60, 'robot3 moving for the fleet')
    reason = fleet.refused(fleet.nav['robot3'], nav_goal(0.25, 0.25, 0.0))
    assert reason.startswith(f'robot3 is moving for the fleet (fleet goal {fleet_id})'), reason
    reason = fleet.refused(fleet.dock, Dock.Goal(robot_a='robot1', robot_b='robot3',
                                                 mode=Dock.Goal.MODE_LATERAL))
    assert reason.startswith(f'robot_b: robot3 is moving for the fleet (fleet goal {fleet_id})'), reason
    # The fleet's goal was not preempted: it ends with robot3 at its goal (ground truth).
    response = fleet.result(handle, 90)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    truth = fleet.fresh_truth()['robot3']
    assert math.hypot(truth.x - goal_xy[0], truth.y - goal_xy[1]) < 0.08, truth
    # Idle again: a direct goal is accepted, as without a fleet.
    fleet.wait_mode('robot3', 'idle')
    back = nav_goal(goal_xy[0], goal_xy[1] - 0.1, math.pi / 2)
    direct = fleet.spin_until(fleet.nav['robot3'].send_goal_async(back), 10, 'goal response')
    assert direct.accepted, fleet.rejection_reason(back, 1)
    done = fleet.result(direct, 60)
    assert done.status == GoalStatus.STATUS_SUCCEEDED, done.result.error_msg
    assert fleet.commanders.movers('robot3') == ['/navigate_server_0'], \
        fleet.commanders.movers('robot3')
    fleet.commanders.check()


def test_a_dock_with_a_robot_in_its_way_is_refused_with_its_name_and_nothing_moves(fleet):
    """robot3 (near (0.25, 3.15) after the test before) docking to robot2: the line robot3 sweeps to
    robot2 passes within a robot's radius of robot1's centre, so robot3 would hit robot1. The fleet
    planner refuses the dock's claim, naming robot1, before anything moves (a dock drives robot3
    outside every fleet plan)."""
    before = fleet.fresh_truth()
    p, q, r = before['robot3'], before['robot2'], before['robot1']
    t = ((r.x - p.x) * (q.x - p.x) + (r.y - p.y) * (q.y - p.y)) / ((q.x - p.x) ** 2 + (q.y - p.y) ** 2)
    t = min(max(t, 0.0), 1.0)
    miss = math.hypot(p.x + t * (q.x - p.x) - r.x, p.y + t * (q.y - p.y) - r.y)
    assert miss < 0.15, f'the set-up: robot1 is {miss:.3f} m from the line robot3 -> robot2'
    future = fleet.dock.send_goal_async(Dock.Goal(robot_a='robot2', robot_b='robot3',
                                                  mode=Dock.Goal.MODE_LATERAL))
    handle = fleet.spin_until(future, 20, 'dock goal response')
    if handle.accepted:
        response = fleet.result(handle, 60)
        assert response.status == GoalStatus.STATUS_ABORTED, response.result.error_msg
        reason = response.result.error_msg
    else:
        reason = fleet.rejection_reason(Dock.Goal(robot_a='robot2', robot_b='robot3',
                                                  mode=Dock.Goal.MODE_LATERAL), 5)
    assert 'robot1 is in the way of robot3 docking to robot2' in reason, reason
    for robot in ROBOTS:
        fleet.wait_mode(robot, 'idle')
    after = fleet.fresh_truth()
    for robot in ROBOTS:
        moved = math.hypot(after[robot].x - before[robot].x, after[robot].y - before[robot].y)
        assert moved < 0.01, f'{robot} moved {moved:.3f} m'
    fleet.commanders.check()
