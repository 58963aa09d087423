"""The fleet over real DDS: the launcher starts simulated robots (one process per robot part) and the
fleet planner; FleetMove goals move them. Collisions are judged on the simulator's ground truth:
robot centres closer than two footprint radii (0.30 m)."""
from __future__ import annotations

import math
import os
import re
import signal
import time

import pytest
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import FleetMove

from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id
from fleet_client import FOOTPRINT_RADIUS_M, FleetClient

Result = FleetMove.Result
COLLISION_M = 2 * FOOTPRINT_RADIUS_M
# FleetMove alone: no task dispatcher, no dock coordinator (two processes fewer to start and run).
MOVE_ONLY = ('--no-tasks', '--no-docking')
pytestmark = pytest.mark.timeout(400)

# A junction of two corridors 7 cells long, with side pockets: four robots crossing it from the four
# ends need 12 steps (makespan; 6 without the others), so some must wait.
CROSSING_MAP = """type octile
height 7
width 7
map
@@@.@@@
@@...@@
@.@.@.@
.......
@.@.@.@
@@...@@
@@@.@@@
"""


def launch_fleet(domain: int, *args: str, per_robot: bool = False) -> tuple[Process, dict[str, int]]:
    """The launcher; ``per_robot``: one process per robot part (so that one robot can be killed),
    else the launcher's grouping (all robots' simulators in one process: fewer processes to start
    on a loaded machine)."""
    grouping = ['--group-size', '1'] if per_robot else []
    launcher = Process(omnifleet_command('launch', '--sim', *grouping, *args), ros_env(domain), 'launch')
    launcher.wait_for_line(r'\[launch\] ready: ', 150)
    pids = {m.group(1): int(m.group(2)) for m in
            re.finditer(r'started (\S+) pid (\d+)', launcher.output)}
    return launcher, pids


@pytest.fixture(scope='module')
def warehouse():
    domain = unique_domain_id()
    names = [f'robot{i}' for i in range(1, 7)]
    # Ideal plant: odometry is the truth, so every ground-truth figure here is the fleet's doing.
    # --no-respawn: test_killing_a_robot_mid_mission wants its robot to stay dead.
    launcher, pids = launch_fleet(domain, '--robots', '6', '--noise', 'ideal', '--localization', 'odom',
                                  '--no-respawn', *MOVE_ONLY, per_robot=True)
    client = FleetClient(domain, names)
    try:
        client.wait_ready()
        yield client, launcher, pids
    finally:
        client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(120))


def cell(c: int, r: int, theta: float = 0.0) -> tuple[float, float, float]:
    return ((c + 0.5) * 0.5, (r + 0.5) * 0.5, theta)


def run_goal(client: FleetClient, goal, timeout_s: float = 200.0):
    client.reset_gap()
    handle = client.send(goal)
    assert handle.accepted, client.rejection_reason(goal)
    return client.result(handle, timeout_s)


def assert_arrived(client: FleetClient, response, goal, truth_tolerance_m: float = 0.03) -> None:
    """Every robot arrived: its reported final pose within the navigate tolerances, its simulated
    true position within ``truth_tolerance_m`` (the localization error at the end)."""
    r = response.result
    assert response.status == GoalStatus.STATUS_SUCCEEDED, r.error_msg
    assert r.error_code == Result.NONE and r.error_msg == ''
    assert [o.name for o in r.outcomes] == list(goal.robots)
    truths = client.fresh_truth()
    for o, g in zip(r.outcomes, goal.goals):
        assert o.error_code == 0, o.error_msg
        assert math.hypot(o.final_pose.x - g.x, o.final_pose.y - g.y) < 0.015, o
        assert abs(math.remainder(o.final_pose.theta - g.theta, 2 * math.pi)) < 0.03
        truth = truths[o.name]
        assert math.hypot(truth.x - g.x, truth.y - g.y) < truth_tolerance_m, (o.name, truth)


@pytest.mark.parametrize('robots, points, fields, reason', [
    (['robot1', 'robot9'], [cell(0, 2), cell(1, 2)], {}, "robots[1]: unknown robot 'robot9'"),
    (['robot1', 'robot2'], [cell(0, 2)], {}, 'goals: 1 goal(s) for 2 robot(s)'),
    (['robot1', 'robot1'], [cell(0, 2), cell(1, 2)], {}, "robots[1]: 'robot1' is listed twice"),
    (['robot1'], [(30.0, 0.25, 0.0)], {}, 'goals[0]: (30, 0.25) m is outside the map'),
    (['robot1'], [cell(1, 1)], {}, 'which is an obstacle'),
    (['robot1', 'robot2'], [cell(3, 2), (1.8, 1.2, 0.0)], {}, 'goals[1]: cell (3, 2) is also the goal'),
    (['robot1'], [cell(1, 0)], {}, 'occupied by robot2, which is not part of this goal'),
    (['robot1'], [cell(0, 2)], {'algorithm': 'magic'}, "algorithm: unknown 'magic'"),
    ([], [], {}, 'robots: empty'),
])
def test_bad_fleet_goals_are_rejected_with_a_reason(warehouse, robots, points, fields, reason):
    client, _, _ = warehouse
    goal = client.goal(robots, points, **fields)
    handle = client.send(goal)
    assert not handle.accepted
    assert reason in client.rejection_reason(goal)


def test_cancel_stops_the_fleet_at_cell_centres(warehouse):
    client, _, _ = warehouse
    goal = client.goal(['robot1'], [cell(0, 6)])          # 3 m down the first cross aisle
    start = client.truth['robot1']
    handle = client.send(goal)
    assert handle.accepted
    client.spin_for(4.0)
    client.spin_until(handle.cancel_goal_async(), 10)
    response = client.result(handle, 20)
    assert response.status == GoalStatus.STATUS_CANCELED
    assert response.result.error_code == Result.CANCELED
    client.spin_for(4.0)
    p = client.truth['robot1']
    assert p.y - start.y > 0.4                           # it had moved on by a cell at least
    cx, cy = (math.floor(p.x / 0.5) + 0.5) * 0.5, (math.floor(p.y / 0.5) + 0.5) * 0.5
    assert math.hypot(p.x - cx, p.y - cy) < 0.03, p      # parked at a cell centre
    # The fleet takes the next goal from there.
    back = client.goal(['robot1'], [cell(0, 0)])
    assert_arrived(client, run_goal(client, back), back)


def test_two_robots_swap_places_in_a_dead_end(warehouse):
    client, _, _ = warehouse
    # robot5 at (4, 0) sits in a dead end (robot4 on its left, a rack below); robot6 at (5, 0) by
    # a cross aisle: they can only swap by using the cross aisle and the aisle beyond.
    goal = client.goal(['robot5', 'robot6'], [cell(5, 0, 1.0), cell(4, 0, -1.0)])
    response = run_goal(client, goal)
    assert_arrived(client, response, goal)
    assert client.min_gap_m > COLLISION_M, client.min_gap_pair
    states = {p.state for _, fb in client.feedback for p in fb.robots}
    assert {'waiting', 'moving', 'arrived'} <= states
    last = {p.name: p for p in client.feedback[-1][1].robots}
    assert last['robot5'].progress == 1.0 and last['robot5'].step == last['robot5'].steps > 0


def test_six_robots_cross_one_of_them_at_half_speed(warehouse):
    client, _, pids = warehouse
    client.set_speed_scales('mock_bridge_2', [0.5])          # robot3 at half speed
    try:
        # Every robot to the aisle below, in reverse order: they funnel through two cross aisles.
        goal = client.goal([f'robot{i}' for i in range(1, 7)],
                           [cell(6 - i, 2, math.pi / 2) for i in range(1, 7)])
        start = time.monotonic()
        response = run_goal(client, goal, 300)
        assert_arrived(client, response, goal)
        assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
        print(f'six robots crossed in {time.monotonic() - start:.1f} s; closest '
              f'{client.min_gap_m:.3f} m ({client.min_gap_pair})')
    finally:
        client.set_speed_scales('mock_bridge_2', [1.0])


def test_killing_a_robot_mid_mission_is_reported_by_name_promptly(warehouse):
    client, launcher, pids = warehouse
    # Three robots back to the top aisle (from the aisle below, where the previous test left them;
    # a goal is planned from wherever the robots are).
    goal = client.goal(['robot4', 'robot5', 'robot6'], [cell(3, 0), cell(4, 0), cell(5, 0)])
    client.reset_gap()
    client.feedback.clear()
    handle = client.send(goal)
    assert handle.accepted, client.rejection_reason(goal)
    client.spin_for(6.0)
    victim = 'robot4'
    killed = time.monotonic()
    for part in ('mock_bridge', 'navigate_server'):
        os.killpg(pids[f'{part}[{victim}]'], signal.SIGKILL)
    reported = None
    while time.monotonic() - killed < 10.0 and reported is None:
        client.spin_for(0.05)
        for t, fb in client.feedback:
            if t > killed and any(p.name == victim and p.state == 'unresponsive' for p in fb.robots):
                reported = t - killed
                break
    assert reported is not None, 'the killed robot was never reported unresponsive'
    # The verdict comes at the fleet planner's unresponsive_timeout_s (1.2 s): 1.2-1.3 s after the
    # kill on an idle machine, 2.9 s seen under the suite's own load. The bound says "promptly, by
    # its own timeout, not stuck"; the latency itself belongs in a benchmark, not in a timed test.
    assert reported < 5.0, f'reported after {reported:.2f} s'
    response = client.result(handle, 200)
    r = response.result
    assert response.status == GoalStatus.STATUS_ABORTED
    assert r.error_code == Result.ROBOT_UNRESPONSIVE and victim in r.error_msg
    outcomes = {o.name: o for o in r.outcomes}
    assert outcomes[victim].error_code == Result.ROBOT_UNRESPONSIVE
    # The others arrived or were held (never driven into the dead robot).
    for name, o in outcomes.items():
        if name != victim:
            assert o.error_code in (Result.NONE, Result.ROBOT_FAILED), o
    assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
    print(f'{victim} reported unresponsive {reported:.2f} s after the kill: {r.error_msg}')


def test_corridor_crossings_and_a_junction_from_a_scenario_file(tmp_path):
    (tmp_path / 'maps').mkdir()
    (tmp_path / 'maps' / 'crossing.map').write_text(CROSSING_MAP)
    starts = {'east': (0, 3), 'west': (6, 3), 'south': (3, 0), 'north': (3, 6)}
    goals = {'east': (6, 3), 'west': (0, 3), 'south': (3, 6), 'north': (3, 0)}
    lines = ['map: maps/crossing.map', 'cell_size_m: 0.5', 'robots:']
    for name, (c, r) in starts.items():
        x, y, _ = cell(c, r)
        lines.append(f'  - {{name: {name}, start: {{x: {x}, y: {y}, theta: 0.0}}}}')
    scenario = tmp_path / 'crossing.yaml'
    scenario.write_text('\n'.join(lines) + '\n')
    domain = unique_domain_id()
    launcher, _ = launch_fleet(domain, '--scenario', str(scenario), '--noise', 'ideal',
                               '--localization', 'odom', *MOVE_ONLY)
    client = FleetClient(domain, list(starts))
    try:
        client.wait_ready()
        for name, (c, r) in starts.items():      # robots start at the scenario's poses
            x, y, _ = cell(c, r)
            assert math.hypot(client.truth[name].x - x, client.truth[name].y - y) < 1e-6
        goal = client.goal(list(goals), [cell(*goals[n]) for n in goals])
        response = run_goal(client, goal, 300)
        assert_arrived(client, response, goal)
        assert client.min_gap_m > COLLISION_M, (client.min_gap_m, client.min_gap_pair)
        waited = {p.name for _, fb in client.feedback for p in fb.robots if p.state == 'waiting'}
        assert waited, 'nobody ever waited: the crossing was not exercised'
    finally:
        client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(80))


def test_a_fleet_goal_sent_the_moment_the_launcher_is_ready_is_accepted():
    # The demo's first step: a FleetMove as soon as the launcher prints ready (fused localization,
    # whose pose starts later than odometry). Every robot must then have a pose at the planner.
    domain = unique_domain_id()
    launcher, _ = launch_fleet(domain, '--robots', '2', '--noise', 'ideal')
    client = FleetClient(domain, ['robot1', 'robot2'])
    try:
        client.spin_while_not(client.client.server_is_ready, 30, '/fleet/move not visible')
        goal = client.goal(['robot1'], [cell(0, 2)])
        handle = client.send(goal)
        assert handle.accepted, client.rejection_reason(goal)
        response = client.result(handle, 120)
        assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    finally:
        client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(60))
