"""Hostile goals to one launched simulated fleet (2 robots, the warehouse map, its dashboard), over
DDS to every action server and over HTTP to the dashboard; every node the launcher started is
alive after each test and at the end. One launch for the three parts, in this order:

- Issue 12's reproductions of hostile values: each is rejected at once with the field and its
  range. Before: FleetMove x = 1e308 killed the fleet planner with SIGSEGV (an OverflowError of
  ``floor(1e308 / 0.5 m)`` escaping the goal callback, which rclpy's EventsExecutor does not
  survive); NavigateWaypoints x = 1e308 was accepted; the dashboard's POST of it took the fleet
  planner down; ``/fleet/dock`` with an unknown robot_b was accepted and aborted later; ``1e9`` in
  a send-goal goal was the string '1e9'.
- Bursts: a hundred goals sent at once to one action server, from one client, are each answered
  (accepted, or rejected with its own reason). Before: rclpy's default service QoS keeps the last
  10 requests and responses, so with more than 10 goals in flight some were never answered and
  their clients waited for ever (seen by the goal fuzzer with 15 in flight); rejection reasons went
  out on a depth-10 topic and were lost in bursts too.
- Fuzz: generated goals (extreme floats, NaN, huge lists, odd strings, unknown robots). Every goal
  is answered within a timeout (accepted, then canceled at once, or rejected with a non-empty
  published reason; the dashboard answers 200, 400 or 422 with a message).

Hypothesis runs derandomized (the same goals every run), without shrinking, in batches of goals
sent at once; each server first gets one explicit batch of the most hostile goals (NaN and infinite
floats, the largest finite ones, lists over the limit, 5000-character strings, 400 robots, unknown
and repeated names) and one goal it accepts. Goals a robot's server would accept (it has no map)
are sent to the robot's own cell, so that the accepted-and-canceled ones never add up to a drift
into a rack or the other robot. ``OMNIFLEET_FUZZ_SCALE`` multiplies the number of generated
examples: the suite runs 0.25 of the base counts (about 600 goals), bench/fuzz_goals.py runs
``--scale`` times them (1: over 2000 goals); ``OMNIFLEET_FUZZ_COUNTS=FILE`` writes the counts as JSON.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import subprocess
from types import SimpleNamespace

import pytest
from hypothesis import HealthCheck, Phase, example, given, settings, strategies as st
from omnifleet_interfaces.action import Dock, ExecuteTask, FleetMove, NavigateWaypoints, Undock
from omnifleet_interfaces.msg import Waypoint

from omnifleet_core.control import controller_names
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.validation import check_navigate_goal
from omnifleet_ros.testing import omnifleet_command, ros_env, unique_domain_id
from goal_probe import (ROBOTS, GoalProbe, dead_nodes, free_port, launch_fleet, post,
                        wait_for_dashboard)

# The suite's share of the base example counts below (bench/fuzz_goals.py: --scale of them).
SCALE = float(os.environ.get('OMNIFLEET_FUZZ_SCALE', '0.25'))
# Goals per generated example, sent at once: at most 10, the depth of an action server's goal
# service queue (rclpy's default services QoS, KEEP_LAST 10; with 15 in flight at once, 4 went
# unanswered by a busy navigate server); the dashboard takes 5 at once (its HTTP server's listen
# backlog: more connections at once were reset).
BATCH = 10
HTTP_AT_ONCE = 5
pytestmark = pytest.mark.timeout(int(300 + 200 * SCALE))
COUNTS: Counter = Counter()              # goals per server and outcome, over the module


def examples(n: int) -> settings:
    return settings(max_examples=max(1, int(n * SCALE)), deadline=None, derandomize=True,
                    database=None, phases=[Phase.explicit, Phase.generate],  # no shrinking over DDS
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much,
                                           HealthCheck.large_base_example])


# ----- strategies --------------------------------------------------------------------------------
floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, sys.float_info.max, -0.0,
                     5e-324, 1e9, -1e-9]),
    st.floats(-1.0, 13.0))                # inside or near the map
# ROS strings travel as C strings (no NUL) of UTF-8 (no lone surrogates).
odd_text = st.one_of(
    st.text(st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',)), max_size=40),
    st.sampled_from(['', 'robot1', 'robot2', 'robot9', 'robot1_robot2', 'seed', 'tracker', 'auto',
                     'prioritized', '../robot1', 'robot1/../x', ' robot1', 'ROBOT1', '%s%n',
                     'ü' * 30, '\u202e', 'r' * 70, 'r' * 5000]))
robot_names = st.one_of(st.sampled_from(ROBOTS + ['robot9']), odd_text)


def weighted(*choices):
    """One of the strategies, each with its weight: ``weighted((9, a), (1, b))``."""
    table = [strategy for weight, strategy in choices for _ in range(weight)]
    return st.integers(0, len(table) - 1).flatmap(lambda i: table[i])


def waypoint_lists(max_normal: int = 4):
    """Mostly short lists of any floats; 1 in 20 beyond the limit of 2000 waypoints."""
    return weighted(
        (19, st.lists(st.builds(Waypoint, x=floats, y=floats, theta=floats), max_size=max_normal)),
        (1, st.sampled_from([2001, 3000]).map(lambda n: [Waypoint(x=0.75, y=0.25)] * n)))


# Goals the servers accept, so that accepting and canceling at once is exercised too: a turn on
# the robot's own start cell (robot1 at x = 0.25 m, robot2 at 0.75 m on the top aisle), so that
# canceled goals never add up to a drift.
HOME = {'robot1': (0.25, 0.25), 'robot2': (0.75, 0.25)}


def turn_at_home(robot: str):
    x, y = HOME[robot]
    return st.builds(Waypoint, x=st.just(x), y=st.just(y), theta=st.floats(-3.0, 3.0))


def at_home(goal: NavigateWaypoints.Goal, robot: str) -> NavigateWaypoints.Goal:
    """A generated goal that the server's rules accept (a robot's server has no map: it would
    drive off anywhere until canceled) goes to the robot's own cell instead, with its other
    fields; the hostile ones are sent as generated."""
    if len(goal.waypoints) > NavigateWaypoints.Goal.MAX_WAYPOINTS:
        return goal
    points = [(w.x, w.y, w.theta) for w in goal.waypoints]
    if check_navigate_goal(
            points, goal.max_speed_mps, goal.position_tolerance_m, goal.heading_tolerance_rad,
            goal.controller, goal.earliest_arrival_s, DEFAULT_ROBOT.max_linear_speed_m_s,
            controller_names(), NavigateWaypoints.Goal.MAX_WAYPOINTS) is None:
        x, y = HOME[robot]
        goal.waypoints = [Waypoint(x=x, y=y, theta=w.theta) for w in goal.waypoints]
    return goal


def navigate_goals(robot: str):
    return weighted(
        (9, st.builds(
            NavigateWaypoints.Goal, waypoints=waypoint_lists(), max_speed_mps=floats,
            position_tolerance_m=st.one_of(floats, st.just(0.01)),
            heading_tolerance_rad=st.one_of(floats, st.just(0.02)), controller=odd_text,
            earliest_arrival_s=st.one_of(st.just([]), st.lists(floats, max_size=5))
        ).map(lambda g: at_home(g, robot))),
        (1, st.builds(NavigateWaypoints.Goal, waypoints=st.lists(turn_at_home(robot), min_size=1,
                                                                 max_size=1))))


fleet_goals = weighted(
    (9, st.builds(
        FleetMove.Goal,
        robots=weighted((9, st.lists(robot_names, max_size=4)),
                        (1, st.integers(3, 400).map(lambda n: [f'robot{i}' for i in range(n)]))),
        goals=waypoint_lists(), algorithm=odd_text, planning_time_limit_s=floats)),
    (1, st.builds(FleetMove.Goal, robots=st.just(['robot1']),
                  goals=st.lists(turn_at_home('robot1'), min_size=1, max_size=1))))
dock_goals = st.builds(Dock.Goal, robot_a=robot_names, robot_b=robot_names,
                       mode=st.integers(0, 255))
undock_goals = st.builds(Undock.Goal, coupled_name=st.one_of(robot_names, st.just('robot1_robot2')),
                         separation_m=floats)
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), floats, st.integers(-10**30, 10**30), odd_text),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(odd_text, inner, max_size=3)),
    max_leaves=5)
dashboard_bodies = st.one_of(
    st.fixed_dictionaries({'robot': robot_names, 'x': st.one_of(floats, json_values),
                           'y': st.one_of(floats, json_values)}),
    st.sampled_from(ROBOTS).map(lambda r: {'robot': r, 'x': HOME[r][0], 'y': HOME[r][1]}),
    json_values)


def to_json(body) -> str:
    """JSON text (Python's json writes NaN and Infinity, which its parser, the dashboard's, reads)."""
    return json.dumps(body)


# ----- explicit batches: the most hostile goals, sent every run ------------------------------------
NAN, INF, HUGE, LONG = math.nan, math.inf, sys.float_info.max, 'r' * 5000
TOO_MANY = [Waypoint(x=0.75, y=0.25)] * (NavigateWaypoints.Goal.MAX_WAYPOINTS + 1)


def hostile_navigate(robot: str) -> list:
    x, y = HOME[robot]
    home = [Waypoint(x=x, y=y, theta=0.5)]
    goals = [NavigateWaypoints.Goal(waypoints=[Waypoint(x=NAN, y=y, theta=0.0)]),
             NavigateWaypoints.Goal(waypoints=[Waypoint(x=INF, y=-INF, theta=NAN)]),
             NavigateWaypoints.Goal(waypoints=TOO_MANY),
             NavigateWaypoints.Goal(waypoints=[]),
             NavigateWaypoints.Goal(waypoints=home, max_speed_mps=NAN),
             NavigateWaypoints.Goal(waypoints=home, max_speed_mps=HUGE, controller=LONG),
             NavigateWaypoints.Goal(waypoints=home, position_tolerance_m=-INF,
                                    heading_tolerance_rad=NAN),
             NavigateWaypoints.Goal(waypoints=home, earliest_arrival_s=[NAN, -1e308]),
             NavigateWaypoints.Goal(waypoints=home, controller='\u202e'),
             NavigateWaypoints.Goal(waypoints=home)]                    # accepted, canceled
    return [at_home(g, robot) for g in goals]


HOSTILE_FLEET = [
    FleetMove.Goal(robots=['robot9'], goals=[Waypoint(x=0.25, y=0.25)]),
    FleetMove.Goal(robots=[f'robot{i}' for i in range(400)], goals=[Waypoint(x=0.25, y=0.25)]),
    FleetMove.Goal(robots=['robot1', 'robot1'], goals=[Waypoint(x=0.25, y=0.25)] * 2),
    FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=NAN, y=INF, theta=-INF)]),
    FleetMove.Goal(robots=['robot1'], goals=TOO_MANY),
    FleetMove.Goal(robots=[LONG], goals=[Waypoint(x=0.25, y=0.25)]),
    FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=0.25, y=0.25)], algorithm=LONG),
    FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=0.25, y=0.25)], planning_time_limit_s=NAN),
    FleetMove.Goal(robots=['robot1', 'robot2'], goals=[Waypoint(x=HUGE, y=-HUGE)] * 2,
                   planning_time_limit_s=-INF),
    FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=0.25, y=0.25, theta=0.5)])]
HOSTILE_DOCK = [Dock.Goal(robot_a='robot1', robot_b='robot1'),
                Dock.Goal(robot_a='robot9', robot_b='robot2', mode=255),
                Dock.Goal(robot_a='', robot_b=LONG),
                Dock.Goal(robot_a='robot1', robot_b='robot2', mode=200),
                Dock.Goal(robot_a='../robot1', robot_b='\u202e')] * 2
HOSTILE_UNDOCK = [Undock.Goal(coupled_name='robot1_robot2', separation_m=NAN),
                  Undock.Goal(coupled_name='robot1_robot2', separation_m=-INF),
                  Undock.Goal(coupled_name='robot1_robot2', separation_m=HUGE),
                  Undock.Goal(coupled_name=LONG, separation_m=0.1),
                  Undock.Goal(coupled_name='robot1_robot9', separation_m=0.1)]
HOSTILE_TASKS = [
    ExecuteTask.Goal(pickup=Waypoint(x=NAN, y=1.0), dropoff=Waypoint(x=2.0, y=1.0)),
    ExecuteTask.Goal(pickup=Waypoint(x=1.0, y=1.0), dropoff=Waypoint(x=INF, y=-INF)),
    ExecuteTask.Goal(pickup=Waypoint(x=HUGE, y=HUGE), dropoff=Waypoint(x=-HUGE, y=1.0)),
    ExecuteTask.Goal(pickup=Waypoint(x=1.0, y=1.0), dropoff=Waypoint(x=1.0, y=1.0)),
    ExecuteTask.Goal(pickup=Waypoint(x=-1.0, y=1.0), dropoff=Waypoint(x=2.0, y=1.0)),
    ExecuteTask.Goal(pickup=Waypoint(x=1.0, y=1.0), dropoff=Waypoint(x=2.0, y=1.0),
                     earliest_start_s=NAN),
    ExecuteTask.Goal(pickup=Waypoint(x=1.0, y=1.0), dropoff=Waypoint(x=2.0, y=1.0),
                     earliest_start_s=INF, priority=-2 ** 31),
    ExecuteTask.Goal(pickup=Waypoint(x=1.0, y=1.0), dropoff=Waypoint(x=2.0, y=1.0), name=LONG),
    ExecuteTask.Goal(pickup=Waypoint(x=1.0, y=1.0, theta=NAN), dropoff=Waypoint(x=2.0, y=1.0),
                     needs_pair=True),
    ExecuteTask.Goal(pickup=Waypoint(x=1.0, y=1.0), dropoff=Waypoint(x=2.0, y=1.0),
                     priority=2 ** 31 - 1, needs_pair=True, name='\u202e')]
HOSTILE_BODIES = [{'robot': 'robot1', 'x': NAN, 'y': 0.25}, {'robot': 'robot2', 'x': INF, 'y': -INF},
                  {'robot': 'robot9', 'x': 0.25, 'y': 0.25}, {'robot': LONG, 'x': 0.25, 'y': 0.25},
                  {'robot': 'robot1', 'x': '0.25', 'y': [0.25]}, {'robot': 'robot1', 'x': HUGE, 'y': -HUGE},
                  {'x': 0.25, 'y': 0.25}, [], None, {'robot': 'robot1', 'x': 0.25, 'y': 0.25}]


# ----- the fleet -------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def fleet():
    domain, port = unique_domain_id(), free_port()
    launcher, pids = launch_fleet(domain, port, robots=len(ROBOTS))
    probe = GoalProbe(domain)
    try:
        probe.wait_ready()
        wait_for_dashboard(port, ROBOTS)
        yield SimpleNamespace(probe=probe, launcher=launcher, pids=pids, domain=domain, port=port)
    finally:
        probe.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(80))


def assert_all_alive(fleet) -> None:
    assert not dead_nodes(fleet.launcher, fleet.pids), dead_nodes(fleet.launcher, fleet.pids)


# ----- issue 12's hostile values ---------------------------------------------------------------------
def test_fleet_move_to_1e308_is_rejected_and_the_planner_lives(fleet):
    probe = fleet.probe
    goal = FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=1.0e308, y=0.25, theta=0.0)])
    answer = probe.answer('/fleet/move', goal)
    assert not answer.accepted
    assert answer.reason == 'goals[0]: (1e+308, 0.25) m is outside the map (12.5 x 6.5 m)'
    goal = FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=0.25, y=0.25, theta=1e308)])
    assert probe.answer('/fleet/move', goal).reason.startswith(
        'goals[0].theta: 1e+308 rad is outside two turns either way')
    assert_all_alive(fleet)
    # Still serving: a goal is answered (its own cell: accepted, then canceled at once).
    assert probe.answer('/fleet/move', FleetMove.Goal(
        robots=['robot1'], goals=[Waypoint(x=0.25, y=0.25, theta=0.0)])).accepted


def test_navigate_to_1e308_is_rejected_at_the_goal_callback(fleet):
    probe = fleet.probe
    goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=1.0e308, y=0.25, theta=0.0)])
    answer = probe.answer('/robot1/navigate_waypoints', goal)
    assert not answer.accepted
    assert answer.reason == 'waypoints[0].x: 1e+308 m is outside the workspace (-1000..1000 m)'
    for fields, reason in [({'position_tolerance_m': 1e308}, 'position_tolerance_m: 1e+308 m'),
                           ({'earliest_arrival_s': [1e308]}, 'earliest_arrival_s[0]: 1e+308 s'),
                           ({'controller': 'x' * 5000}, "controller: unknown 'xxxx")]:
        goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=0.75, y=0.25)], **fields)
        answer = probe.answer('/robot2/navigate_waypoints', goal)
        assert not answer.accepted and answer.reason.startswith(reason) and len(answer.reason) < 200
    assert_all_alive(fleet)


def test_dashboard_goal_to_1e308_is_http_400_with_the_reason(fleet):
    status, answer = post(fleet.port, '/api/goal', '{"robot":"robot2","x":1e308,"y":0.25}')
    assert status == 400 and answer['ok'] is False
    assert answer['message'] == 'goal: (1e+308, 0.25) m is outside the map (12.5 x 6.5 m)'
    status, answer = post(fleet.port, '/api/goal', '{"robot":"robot2","x":NaN,"y":0.25}')
    assert status == 400 and answer['message'] == 'goal.x: not a finite number (nan)'
    status, answer = post(fleet.port, '/api/goal', '[' * 2000 + ']' * 2000)
    assert status == 400 and answer['message'].startswith('body: not JSON')
    assert_all_alive(fleet)


def test_dock_with_an_unknown_robot_is_rejected_at_once(fleet):
    probe = fleet.probe
    answer = probe.answer('/fleet/dock', Dock.Goal(robot_a='robot1', robot_b='robot9', mode=0))
    assert not answer.accepted
    assert answer.reason == "robot_b: unknown robot 'robot9'; known: robot1, robot2"
    answer = probe.answer('/fleet/dock', Dock.Goal(robot_a='robot1', robot_b='r' * 500, mode=0))
    assert not answer.accepted and answer.reason.startswith('robot_b: 500 characters is longer')
    assert_all_alive(fleet)


def test_send_goal_reads_1e9_as_a_number(fleet):
    run = subprocess.run(omnifleet_command(
        'send-goal', '/robot1/navigate_waypoints', 'omnifleet_interfaces/action/NavigateWaypoints',
        '{waypoints: [{x: 1e9, y: 0.25, theta: 0.0}]}'), env=ros_env(fleet.domain),
        capture_output=True, text=True, timeout=60)
    assert run.returncode == 1, run.stdout + run.stderr
    assert 'x: 1000000000.0' in run.stdout          # sent as a number, not as the text '1e9'
    assert ('Goal was rejected: waypoints[0].x: 1e+09 m is outside the workspace (-1000..1000 m)'
            in run.stdout)
    assert_all_alive(fleet)


# ----- bursts ----------------------------------------------------------------------------------------
BURST = 100


def test_a_hundred_navigate_goals_at_once_are_each_answered(fleet):
    probe = fleet.probe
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
    assert_all_alive(fleet)


def test_a_hundred_fleet_goals_at_once_are_each_answered(fleet):
    goals = [FleetMove.Goal(robots=[f'robot{10 + i}'], goals=[Waypoint(x=0.25, y=0.25)])
             for i in range(BURST)]
    answers = fleet.probe.answer_all('/fleet/move', goals, timeout_s=60.0)
    assert [a.accepted for a in answers] == [False] * BURST
    assert all(a.reason.startswith(f"robots[0]: unknown robot 'robot{10 + i}'")
               for i, a in enumerate(answers)), [a.reason for a in answers[:3]]
    assert_all_alive(fleet)


# ----- fuzz ------------------------------------------------------------------------------------------
def run_batch(probe: GoalProbe, action: str, goals: list) -> None:
    COUNTS.setdefault('start', time.monotonic())
    for answer in probe.answer_all(action, goals):
        COUNTS['goals'] += 1
        COUNTS[f'{action} accepted' if answer.accepted else f'{action} rejected'] += 1
        if not answer.accepted:
            assert answer.reason.strip(), f'{action}: rejected without a reason'
            assert len(answer.reason) <= 400, answer.reason


@pytest.mark.parametrize('robot', ROBOTS)
def test_navigate_servers(fleet, robot):
    probe = fleet.probe

    @examples(30)
    @example(hostile_navigate(robot))
    @given(st.lists(navigate_goals(robot), min_size=BATCH, max_size=BATCH))
    def run(goals):
        run_batch(probe, f'/{robot}/navigate_waypoints', goals)
    run()


def test_fleet_move(fleet):
    probe = fleet.probe

    @examples(40)
    @example(HOSTILE_FLEET)
    @given(st.lists(fleet_goals, min_size=BATCH, max_size=BATCH))
    def run(goals):
        run_batch(probe, '/fleet/move', goals)
    run()


def test_dock_and_undock(fleet):
    probe = fleet.probe

    @examples(30)
    @example(HOSTILE_DOCK, HOSTILE_UNDOCK)
    @given(st.lists(dock_goals, min_size=BATCH, max_size=BATCH),
           st.lists(undock_goals, min_size=BATCH // 2, max_size=BATCH // 2))
    def run(docks, undocks):
        run_batch(probe, '/fleet/dock', docks)
        run_batch(probe, '/fleet/undock', undocks)
    run()


task_points = weighted((3, st.builds(Waypoint, x=floats, y=floats, theta=floats)),
                       (1, st.builds(Waypoint, x=st.floats(0.0, 12.4), y=st.floats(0.0, 6.4),
                                     theta=st.floats(-3.0, 3.0))))
task_goals = st.builds(
    ExecuteTask.Goal, pickup=task_points, dropoff=task_points,
    priority=st.one_of(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 100)),
    earliest_start_s=st.one_of(floats, st.just(0.0)), needs_pair=st.booleans(), name=odd_text)


def test_task(fleet):
    probe = fleet.probe

    @examples(30)
    @example(HOSTILE_TASKS)
    @given(st.lists(task_goals, min_size=BATCH, max_size=BATCH))
    def run(goals):
        run_batch(probe, '/fleet/task', goals)
    run()


def test_dashboard(fleet):
    port = fleet.port
    pool = ThreadPoolExecutor(HTTP_AT_ONCE)

    def one(body):
        status, answer = post(port, '/api/goal', to_json(body))
        if status == 200:                  # sent and accepted: cancel it at once
            post(port, '/api/cancel', json.dumps({'robot': body['robot']}))
        return status, answer

    @examples(60)
    @example(HOSTILE_BODIES)
    @given(st.lists(dashboard_bodies, min_size=BATCH, max_size=BATCH))
    def run(bodies):
        for status, answer in pool.map(one, bodies):
            COUNTS['goals'] += 1
            COUNTS[f'dashboard {status}'] += 1
            assert status in (200, 400, 422), (status, answer)
            message = answer.get('message', '')
            assert message.strip() and 'no answer from the action server' not in message, answer
    try:
        run()
    finally:
        pool.shutdown()


def test_every_node_is_alive_and_every_goal_was_answered(fleet):
    probe = fleet.probe
    assert_all_alive(fleet)
    # Each server still answers.
    assert not probe.answer('/fleet/move', FleetMove.Goal()).accepted
    assert not probe.answer('/robot1/navigate_waypoints', NavigateWaypoints.Goal()).accepted
    assert not probe.answer('/fleet/dock', Dock.Goal()).accepted
    assert not probe.answer('/fleet/task', ExecuteTask.Goal()).accepted   # pick-up equals drop-off
    COUNTS['seconds'] = round(time.monotonic() - COUNTS.pop('start', time.monotonic()), 1)
    print(f'fuzz counts: {dict(COUNTS)}')
    path = os.environ.get('OMNIFLEET_FUZZ_COUNTS')
    if path:
        with open(path, 'w', encoding='utf-8') as f:
            json.dump(dict(COUNTS), f, indent=1, sort_keys=True)
    assert COUNTS['goals'] >= int(2000 * min(SCALE, 1.0)), dict(COUNTS)
