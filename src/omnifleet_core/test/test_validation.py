"""Bounded values (omnifleet_core.validation, omnifleet_core.fleet.requests): for any input, a check
returns either a reason naming the field or None, and what it lets through is handled downstream
without raising (the controllers, the time limits, the grid's cell arithmetic)."""
from __future__ import annotations

import math
import sys

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from omnifleet_core.control import make_controller
from omnifleet_core.control.base import describe_miss, goal_time_limit_s
from omnifleet_core.fleet import check_move_request, default_scenario
from omnifleet_core.fleet.requests import (check_dashboard_command, check_dock_request,
                                           check_move_options, check_undock_request)
from omnifleet_core.geometry import Pose2D
from omnifleet_core.paths import path_length_m
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.validation import (MAX_HEADING_RAD, WORKSPACE_M, check_name, check_navigate_goal,
                                       check_number, guarded, require_parameters)

SPEED = DEFAULT_ROBOT.max_linear_speed_m_s
CONTROLLERS = ['seed', 'tracker']
GRID = default_scenario(2).grid.inflated(DEFAULT_ROBOT.footprint_radius_m)
KNOWN = ['robot1', 'robot2', 'robot3']

# Every kind of float: nan, +-inf, +-0.0, subnormals, the largest finite, 1e308, ordinary values.
floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, sys.float_info.max, -0.0, 0.0,
                     5e-324, sys.float_info.min, 1e-300]),
    st.floats(-20.0, 20.0))
texts = st.one_of(st.text(max_size=80), st.sampled_from(['', 'seed', 'tracker', 'robot1', 'robot9',
                                                         'a' * 5000, '../x', 'robot1\x00', 'ü']))
numbers = st.one_of(floats, st.integers(), st.integers(min_value=10**400, max_value=10**400 + 1),
                    st.booleans(), st.none(), texts)
FAST = settings(max_examples=200, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])


def _is_reason(reason, field: str = '') -> bool:
    return isinstance(reason, str) and 0 < len(reason) <= 400 and (not field or field in reason)


@FAST
@given(value=numbers, low=st.floats(-1e6, 1e6), span=st.floats(0.0, 1e6), low_open=st.booleans())
def test_check_number_passes_exactly_the_finite_values_in_range(value, low, span, low_open):
    high = low + span
    reason = check_number(value, 'f', low, high, 'm', low_open=low_open)
    inside = (isinstance(value, (int, float)) and not isinstance(value, bool)
              and abs(value) < 1e300 and math.isfinite(float(value))
              and (low < value if low_open else low <= value) and value <= high)
    assert (reason is None) == inside, (value, reason)
    if reason is not None:
        assert _is_reason(reason, 'f: ')


def test_check_number_reasons_name_the_field_and_the_range():
    assert (check_number(1e308, 'waypoints[0].x', -WORKSPACE_M, WORKSPACE_M, 'm', 'the workspace')
            == 'waypoints[0].x: 1e+308 m is outside the workspace (-1000..1000 m)')
    assert check_number(math.nan, 'x', 0, 1) == 'x: not a finite number (nan)'
    assert check_number('1e9', 'x', 0, 1) == "x: expected a number, got '1e9'"
    assert check_number(0.0, 'tol', 0.0, 1.0, 'm', low_open=True) == \
        'tol: 0 m is outside the range (> 0 and <= 1 m)'
    assert check_number(10**400, 'x', 0, 1).startswith('x: 1000000')   # an int beyond any float


@FAST
@given(value=texts)
def test_check_name_accepts_only_short_ros_names(value):
    reason = check_name(value, 'robot')
    ok = (0 < len(value) <= 64 and value[0].isascii() and value[0].isalpha()
          and all(c.isascii() and (c.isalnum() or c == '_') for c in value))
    assert (reason is None) == ok
    if reason:
        assert _is_reason(reason, 'robot: ') and len(reason) < 200    # never the whole string


waypoint = st.tuples(floats, floats, floats)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(waypoints=st.one_of(st.lists(waypoint, max_size=6),
                           st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-7, 7)),
                                    min_size=1, max_size=4)),
       speed=floats, position_tol=floats, heading_tol=floats, controller=texts,
       times=st.one_of(st.just([]), st.lists(floats, max_size=6)))
def test_navigate_goal_is_rejected_with_a_reason_or_followed_without_raising(
        waypoints, speed, position_tol, heading_tol, controller, times):
    reason = check_navigate_goal(waypoints, speed, position_tol, heading_tol, controller, times,
                                 SPEED, CONTROLLERS, 2000)
    if reason is not None:
        assert _is_reason(reason)
        return
    # Accepted: what the navigate server then does with it does not raise.
    start = Pose2D(0.25, 0.25, 0.0)
    poses = [Pose2D(x, y, t) for x, y, t in waypoints]
    for name in controller and [controller] or CONTROLLERS:
        c = make_controller(name, DEFAULT_ROBOT)
        c.start(poses, start, speed, position_tol, heading_tol, list(times) or None)
        limit = goal_time_limit_s([start] + poses, speed, times)
        assert math.isfinite(limit) and limit > 0
        assert math.isfinite(path_length_m([start] + poses))
        pose = start
        for k in range(3):
            command, status = c.update(pose, 0.05 * k, 0.05)
            assert all(math.isfinite(v) for v in (command.vx, command.vy, command.wz))
        describe_miss(pose, poses[-1])


@pytest.mark.parametrize('count, reason', [
    (0, 'waypoints: empty; give at least one waypoint'),
    (2001, 'waypoints: 2001 waypoints is more than the limit of 2000'),
])
def test_navigate_goal_list_sizes(count, reason):
    assert check_navigate_goal([(0.0, 0.0, 0.0)] * count, 0.2, 0.01, 0.02, '', [], SPEED,
                               CONTROLLERS, 2000).startswith(reason)


def test_navigate_goal_reasons():
    def check(points, speed=0.2, tol=0.01, heading=0.02, controller='', times=()):
        return check_navigate_goal(points, speed, tol, heading, controller, times, SPEED, CONTROLLERS,
                                   2000)
    assert check([(1e308, 0.25, 0.0)]) == \
        'waypoints[0].x: 1e+308 m is outside the workspace (-1000..1000 m)'
    assert check([(0.0, 0.0, 0.0), (0.0, math.inf, 0.0)]) == 'waypoints[1].y: not a finite number (inf)'
    assert check([(0.0, 0.0, 40.0)]).startswith('waypoints[0].theta: 40 rad is outside two turns')
    assert check([(0.0, 0.0, 0.0)], speed=0.5).startswith('max_speed_mps: 0.500 m/s is above what')
    assert check([(0.0, 0.0, 0.0)], speed=-0.0).startswith('max_speed_mps: -0 m/s is outside')
    assert check([(0.0, 0.0, 0.0)], tol=1e308).startswith('position_tolerance_m: 1e+308 m is outside')
    assert check([(0.0, 0.0, 0.0)], heading=5e-324) is None            # tiny, but > 0: arrives
    assert check([(0.0, 0.0, 0.0)], controller='x' * 10000).startswith("controller: unknown 'xxx")
    assert len(check([(0.0, 0.0, 0.0)], controller='x' * 10000)) < 200
    assert check([(0.0, 0.0, 0.0)], times=[1e308]).startswith('earliest_arrival_s[0]: 1e+308 s')


goal_point = st.tuples(floats, floats, floats)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(robots=st.lists(st.one_of(st.sampled_from(KNOWN + ['robot9']), texts), max_size=5),
       goals=st.lists(st.one_of(goal_point, st.tuples(st.floats(0, 12.5), st.floats(0, 6.5),
                                                      st.floats(-4, 4))), max_size=5),
       algorithm=texts, limit=numbers)
def test_move_request_is_rejected_with_a_reason_or_its_cells_exist(robots, goals, algorithm, limit):
    reason = (check_move_request(robots, goals, KNOWN, GRID)
              or check_move_options(algorithm, limit, ['auto', 'prioritized']))
    if reason is not None:
        assert _is_reason(reason)
        return
    for x, y, theta in goals:
        col, row = GRID.world_to_cell(x, y)
        assert not GRID.blocked[row, col] and abs(theta) <= MAX_HEADING_RAD


def test_move_request_huge_values_and_lists():
    assert check_move_request(['robot1'], [(1e308, 0.25, 0.0)], KNOWN, GRID) == \
        'goals[0]: (1e+308, 0.25) m is outside the map (12.5 x 6.5 m)'
    assert check_move_request(['robot1'], [(0.25, -1e308, 0.0)], KNOWN, GRID).startswith(
        'goals[0]: (0.25, -1e+308) m is outside the map')
    assert check_move_request(['robot1'] * 100000, [], KNOWN, GRID).startswith(
        'robots: 100000 robots is more than the fleet has (3')
    assert check_move_request(['x' * 100], [(0.25, 0.25, 0.0)], KNOWN, GRID).startswith(
        'robots[0]: 100 characters is longer than the limit of 64')
    assert check_move_options('', 1e308, ['auto']).startswith('planning_time_limit_s: 1e+308 s')
    assert check_move_options('a' * 999, 10.0, ['auto']).startswith("algorithm: unknown 'aaa")


def test_world_to_cell_raises_value_error_for_any_point_outside():
    for x, y in ((1e308, 0.0), (0.0, -1e308), (math.inf, 0.0), (math.nan, 0.0), (12.5, 0.0)):
        with pytest.raises(ValueError, match='outside the map'):
            GRID.world_to_cell(x, y)


def test_dock_requests_name_known_robots():
    assert check_dock_request('robot1', 'robot2', KNOWN) is None
    assert check_dock_request('robot1', 'robot9', KNOWN) == \
        "robot_b: unknown robot 'robot9'; known: robot1, robot2, robot3"
    assert check_dock_request('', 'robot2', KNOWN) == 'robot_a, robot_b: both robots must be named'
    assert check_dock_request('robot2', 'robot2', KNOWN) == "robot_b: 'robot2' cannot dock to itself"
    assert check_dock_request('robot1', 'r' * 65, KNOWN).startswith('robot_b: 65 characters')
    assert check_dock_request('robot1', '../robot2', KNOWN).startswith("robot_b: '../robot2' is not")
    assert check_undock_request('robot1_robot2', 0.15, ['robot1_robot2']) is None
    assert check_undock_request('robot1_robot2', math.nan, ['robot1_robot2']) == \
        'separation_m: not a finite number (nan)'
    assert check_undock_request('nope', 0.15, []).startswith("coupled_name: no docked pair 'nope'")


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), floats, st.integers(), texts),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(texts, inner, max_size=3)),
    max_leaves=6)


@FAST
@given(kind=st.sampled_from(['goal', 'cancel']),
       body=st.one_of(json_values, st.fixed_dictionaries(
           {'robot': st.one_of(st.sampled_from(KNOWN), json_values), 'x': json_values,
            'y': json_values}), st.fixed_dictionaries(
           {'robot': st.sampled_from(KNOWN), 'x': floats, 'y': floats})),
       with_map=st.booleans())
def test_dashboard_command_is_rejected_with_a_reason_or_is_a_point_inside(kind, body, with_map):
    box = (0.0, 0.0, 12.5, 6.5) if with_map else None
    reason = check_dashboard_command(kind, body, KNOWN, box)
    if reason is not None:
        assert _is_reason(reason)
        return
    assert body['robot'] in KNOWN
    if kind == 'goal':
        x, y = float(body['x']), float(body['y'])
        bound = (0.0, 12.5) if with_map else (-WORKSPACE_M, WORKSPACE_M)
        assert bound[0] <= x <= bound[1] and math.isfinite(y)


def test_dashboard_command_reasons():
    box = (0.0, 0.0, 12.5, 6.5)
    assert check_dashboard_command('goal', {'robot': 'robot2', 'x': 1e308, 'y': 0.25}, KNOWN, box) \
        == 'goal: (1e+308, 0.25) m is outside the map (12.5 x 6.5 m)'
    assert check_dashboard_command('goal', {'robot': 'robot2', 'x': 1e308, 'y': 0.25}, KNOWN, None) \
        == 'x: 1e+308 m is outside the workspace (-1000..1000 m)'
    assert check_dashboard_command('goal', {'robot': 'robot2', 'x': '1', 'y': 0}, KNOWN, box) == \
        "goal.x: expected a number, got '1'"
    assert check_dashboard_command('goal', {'robot': 'robot2', 'y': 0}, KNOWN, box).startswith(
        'x: missing')
    assert check_dashboard_command('cancel', {'robot': 'robot7'}, KNOWN, box).startswith(
        "robot: unknown 'robot7'")
    assert check_dashboard_command('cancel', {'robot': 'robot1', 'z': 1}, KNOWN, box).startswith(
        "body: unknown field(s) ['z']")


def test_parameters_out_of_range_raise_naming_the_parameter():
    ranges = {'rate_hz': (1.0, 200.0, 'Hz'), 'timeout_s': (0.0, 60.0, 's', True)}
    require_parameters({'rate_hz': 20.0, 'timeout_s': 0.5}, ranges)
    with pytest.raises(ValueError, match=r'rate_hz: 1e\+308 Hz is outside the range \(1..200 Hz\)'):
        require_parameters({'rate_hz': 1e308, 'timeout_s': 0.5}, ranges)
    with pytest.raises(ValueError, match=r'timeout_s: not a finite number \(nan\)'):
        require_parameters({'timeout_s': math.nan}, ranges)


def test_guarded_turns_an_exception_into_a_reason():
    def broken(x):
        return math.floor(x)
    assert guarded(broken, math.inf).startswith('the goal could not be checked (OverflowError')
    assert guarded(lambda: None) is None
