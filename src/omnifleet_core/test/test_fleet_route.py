"""A single robot's route on the map without a fleet (omnifleet_core.fleet.route)."""
from __future__ import annotations

import math

import pytest

from omnifleet_core.fleet.route import RouteError, single_robot_route
from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.planning import load_map
from omnifleet_core.robot import DEFAULT_ROBOT

GRID = load_map(DEFAULT_MAP, cell_size_m=0.5)
FITS = GRID.inflated(DEFAULT_ROBOT.footprint_radius_m)


def _cells_along(points, step_m=0.01):
    """Every cell the straight segments between consecutive points pass over."""
    out = set()
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        n = max(1, int(math.hypot(x1 - x0, y1 - y0) / step_m))
        for k in range(n + 1):
            out.add(GRID.world_to_cell(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n))
    return out


def test_a_goal_across_a_rack_goes_round_it_along_free_cells():
    start = (0.25, 0.25)
    route = single_robot_route(FITS, 'robot1', start, (0.75, 1.25, 0.0))
    assert route[-1] == (0.75, 1.25)
    assert route == [(0.25, 1.25), (0.75, 1.25)]     # column 0 down to row 2, then one cell right
    assert not any(GRID.blocked[r, c] for c, r in _cells_along([start] + route))
    # The straight line would have crossed the rack cell (1, 1).
    assert GRID.blocked[1, 1] and (1, 1) in _cells_along([start, (0.75, 1.25)])


def test_refusals_name_the_field_and_the_reason():
    with pytest.raises(RouteError, match=r'goals\[0\].*obstacle'):
        single_robot_route(FITS, 'robot1', (0.25, 0.25), (0.75, 0.75, 0.0))
    with pytest.raises(RouteError, match=r'goals\[0\].*outside the map'):
        single_robot_route(FITS, 'robot1', (0.25, 0.25), (40.0, 0.25, 0.0))
    with pytest.raises(RouteError, match=r'goals\[0\].x: not a finite number'):
        single_robot_route(FITS, 'robot1', (0.25, 0.25), (math.nan, 0.25, 0.0))
    with pytest.raises(RouteError, match='robot1 stands in cell'):
        single_robot_route(FITS, 'robot1', (0.75, 0.75), (0.25, 0.25, 0.0))
    with pytest.raises(RouteError, match='occupied by robot2'):
        single_robot_route(FITS, 'robot1', (0.25, 0.25), (0.25, 1.25, 0.0), {(0, 2): 'robot2'})


def test_other_robots_are_obstacles_of_the_route():
    # robot2 stands in column 0, row 1: robot1 goes along row 0 to column 5 and back up instead.
    route = single_robot_route(FITS, 'robot1', (0.25, 0.25), (0.25, 1.25, 0.0), {(0, 1): 'robot2'})
    assert (0, 1) not in _cells_along([(0.25, 0.25)] + route)
    with pytest.raises(RouteError, match=r'no path on the map .* \(around robot2, robot3\)'):
        single_robot_route(FITS, 'robot1', (0.25, 0.25), (0.25, 1.25, 0.0),
                           {(0, 1): 'robot2', (1, 0): 'robot3'})
