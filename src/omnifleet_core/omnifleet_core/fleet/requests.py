"""Checks of the fleet's requests before they are accepted: FleetMove and Dock/Undock goals and the
dashboard's commands. The reason names the field, the value and the range (the map, the fleet's
robots, omnifleet_core.validation's bounds); nothing here does arithmetic on a value before it is
known to be a finite number inside the map, so no input can overflow or raise past these checks.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

from omnifleet_core.planning import Grid
from omnifleet_core.validation import (MAX_HEADING_RAD, MAX_NAME_LENGTH, WORKSPACE_M, check_choice,
                                       check_name, check_number, is_number, shown)

MAX_PLANNING_TIME_S = 60.0
"""A FleetMove's planning_time_limit_s is in (0, 60] s: the planner holds the fleet node while it
plans."""


def map_extent(grid: Grid) -> tuple[float, float]:
    """The map's size (width, height) [m]; points in [0, width) x [0, height) are inside."""
    return grid.width * grid.cell_size_m, grid.height * grid.cell_size_m


def check_point_in_map(x, y, field: str, width_m: float, height_m: float,
                       origin_m: tuple[float, float] = (0.0, 0.0)) -> str | None:
    """(x, y) [m] must be finite numbers inside the map [x0, x0 + width) x [y0, y0 + height);
    checked by comparison before any cell arithmetic (a huge finite x overflows
    ``floor(x / cell)``)."""
    for name, value in (('x', x), ('y', y)):
        if not is_number(value):
            return f'{field}.{name}: expected a number, got {shown(value)}'
        if not math.isfinite(value):
            return f'{field}.{name}: not a finite number ({value})'
    x0, y0 = origin_m
    if not (x0 <= x < x0 + width_m and y0 <= y < y0 + height_m):
        where = f'{width_m:g} x {height_m:g} m' + (f' from ({x0:g}, {y0:g}) m' if origin_m != (0.0, 0.0)
                                                  else '')
        return f'{field}: ({x:g}, {y:g}) m is outside the map ({where})'
    return None


def check_move_request(robots: Sequence[str], goals: Sequence[tuple[float, float, float]],
                       known: Sequence[str], fits: Grid, unresponsive: Mapping[str, str] | None = None,
                       busy: Sequence[str] = (), occupied: Mapping[tuple[int, int], str] | None = None
                       ) -> str | None:
    """Why a request to move ``robots`` to ``goals`` ((x [m], y [m], theta [rad]), map frame) cannot
    be accepted, or None.

    ``known``: the fleet's robots; ``fits``: the grid of cells a robot fits in (inflated);
    ``unresponsive``: robot -> why; ``busy``: robots in a running mission; ``occupied``: cell -> the
    robot standing in it (robots outside the request are obstacles, so their cells cannot be goals).
    """
    unresponsive = unresponsive or {}
    occupied = occupied or {}
    if not robots:
        return 'robots: empty; name at least one robot'
    if len(robots) > max(len(known), 1):
        return (f'robots: {len(robots)} robots is more than the fleet has ({len(known)}: '
                f'{", ".join(known[:8])}{", ..." if len(known) > 8 else ""})')
    if len(goals) != len(robots):
        return (f'goals: {len(goals)} goal(s) for {len(robots)} robot(s); give one goal per robot, '
                f'in the same order')
    seen: dict[str, int] = {}
    for i, name in enumerate(robots):
        reason = check_name(name, f'robots[{i}]')
        if reason:
            return reason
        if name in seen:
            return f'robots[{i}]: {name!r} is listed twice (also robots[{seen[name]}])'
        seen[name] = i
        if name not in known:
            return f'robots[{i}]: unknown robot {name!r}; the fleet has {", ".join(known) or "none"}'
        if name in unresponsive:
            return f'robots[{i}]: {name} is unresponsive ({unresponsive[name]})'
        if name in busy:
            return f'robots[{i}]: {name} is busy with another fleet goal; cancel that goal first'
    goal_cells: dict[tuple[int, int], int] = {}
    for i, (x, y, theta) in enumerate(goals):
        reason = (check_point_in_map(x, y, f'goals[{i}]', *map_extent(fits))
                  or check_number(theta, f'goals[{i}].theta', -MAX_HEADING_RAD, MAX_HEADING_RAD,
                                  'rad', 'two turns either way'))
        if reason:
            return reason
        cell = fits.world_to_cell(x, y)
        if fits.blocked[cell[1], cell[0]]:
            return (f'goals[{i}]: ({x:g}, {y:g}) m is in cell {cell}, which is an obstacle '
                    f'(or too narrow for the robot)')
        if cell in goal_cells:
            j = goal_cells[cell]
            return f'goals[{i}]: cell {cell} is also the goal of {robots[j]} (goals[{j}])'
        goal_cells[cell] = i
        other = occupied.get(cell)
        if other is not None and other not in seen:
            return (f'goals[{i}]: cell {cell} is occupied by {other}, which is not part of this goal; '
                    f'add it to the goal or pick another cell')
    return None


def check_move_options(algorithm, planning_time_limit_s, algorithms: Sequence[str]) -> str | None:
    """A FleetMove's planner options: a known algorithm (or empty) and a time limit in
    (0, MAX_PLANNING_TIME_S] s."""
    return (check_choice(algorithm, 'algorithm', algorithms)
            or check_number(planning_time_limit_s, 'planning_time_limit_s', 0.0, MAX_PLANNING_TIME_S,
                            's', low_open=True))


def check_dock_request(robot_a, robot_b, known: Sequence[str]) -> str | None:
    """A Dock goal's robots: two different names of robots that exist (``known``: the robots the
    coordinator watches or hears from)."""
    for field_name, name in (('robot_a', robot_a), ('robot_b', robot_b)):
        if name == '':
            return 'robot_a, robot_b: both robots must be named'
        reason = check_name(name, field_name)
        if reason:
            return reason
    if robot_a == robot_b:
        return f'robot_b: {robot_b!r} cannot dock to itself'
    for field_name, name in (('robot_a', robot_a), ('robot_b', robot_b)):
        if name not in known:
            return (f'{field_name}: unknown robot {name!r}; known: '
                    f'{", ".join(sorted(known)) or "none"}')
    return None


def check_undock_request(coupled_name, separation_m, pairs: Sequence[str]) -> str | None:
    """An Undock goal: a docked pair's name and a separation in [0.02, 1.0] m."""
    reason = check_name(coupled_name, 'coupled_name', 2 * MAX_NAME_LENGTH + 1)
    if reason is None and coupled_name not in pairs:
        reason = (f'coupled_name: no docked pair {coupled_name!r} (docked pairs: '
                  f'{", ".join(sorted(pairs)) or "none"})')
    return reason or check_number(separation_m, 'separation_m', 0.02, 1.0, 'm')


def check_dashboard_command(kind: str, body, robots: Sequence[str],
                            map_box: tuple[float, float, float, float] | None,
                            workspace_m: float = WORKSPACE_M) -> str | None:
    """A dashboard POST body: ``{"robot": NAME}`` for cancel, plus ``"x", "y"`` [m] for goal (JSON
    numbers inside the map ``map_box`` = (x0, y0, width, height) [m] when the dashboard has one,
    else inside +-``workspace_m``)."""
    if not isinstance(body, dict):
        return 'body: need a JSON object'
    allowed = {'robot'} | ({'x', 'y'} if kind == 'goal' else set())
    extra = sorted(str(k) for k in body if k not in allowed)
    if extra:
        return f'body: unknown field(s) {shown(extra)}; a {kind} takes {", ".join(sorted(allowed))}'
    name = body.get('robot')
    reason = check_name(name, 'robot', 2 * MAX_NAME_LENGTH + 1)
    if reason:
        return reason
    if name not in robots:
        return f'robot: unknown {name!r}; known: {", ".join(sorted(robots)) or "none"}'
    if kind != 'goal':
        return None
    x, y = body.get('x'), body.get('y')
    for field_name, value in (('x', x), ('y', y)):
        if value is None:
            return f'{field_name}: missing; need x and y in metres (map frame)'
    if map_box is not None:
        x0, y0, width, height = map_box
        return check_point_in_map(x, y, 'goal', width, height, (x0, y0))
    for field_name, value in (('x', x), ('y', y)):
        reason = check_number(value, field_name, -workspace_m, workspace_m, 'm', 'the workspace')
        if reason:
            return reason
    return None


__all__ = ['MAX_PLANNING_TIME_S', 'check_dashboard_command', 'check_dock_request',
           'check_move_options', 'check_move_request', 'check_point_in_map', 'check_undock_request',
           'map_extent']
