"""One robot's route on the map without a fleet planner (the dashboard of a single-robot launch):
the same goal checks as a FleetMove (omnifleet_core.fleet.requests), then an A* path along the free
cells, as waypoints at its corners. A goal is never sent as a straight line across the map."""
from __future__ import annotations

from typing import Mapping

import numpy as np

from omnifleet_core.planning import Grid
from omnifleet_core.planning.astar import astar

from .requests import check_move_request


class RouteError(ValueError):
    """The goal cannot be routed on the map; the message names the field and the reason."""


def single_robot_route(fits: Grid, name: str, start_xy: tuple[float, float],
                       goal: tuple[float, float, float],
                       occupied: Mapping[tuple[int, int], str] | None = None
                       ) -> list[tuple[float, float]]:
    """Waypoints (x, y) [m] from ``start_xy`` to ``goal`` (x, y, theta), map frame, along a shortest
    4-connected path of the cells a robot fits in (``fits``: the inflated grid), around the cells of
    ``occupied`` (cell -> the other robot standing there): the path's corner cell centres, then the
    goal point itself. RouteError with the reason when the goal or the start is off the free cells or
    no path joins them."""
    occupied = dict(occupied or {})
    reason = check_move_request([name], [goal], [name], fits, occupied=occupied)
    if reason:
        raise RouteError(reason)
    try:
        start = fits.world_to_cell(*start_xy)
    except ValueError:
        raise RouteError(f'{name} is at ({start_xy[0]:.2f}, {start_xy[1]:.2f}) m, outside the map')
    if fits.blocked[start[1], start[0]]:
        raise RouteError(f'{name} stands in cell {start}, which is an obstacle cell of the map')
    target = fits.world_to_cell(goal[0], goal[1])
    blocked = np.array(fits.blocked, copy=True)
    for (col, row), other in occupied.items():
        if other != name and (col, row) != start and fits.in_bounds((col, row)):
            blocked[row, col] = True
    path = astar(Grid(blocked, fits.cell_size_m, fits.name), start, target)
    if path is None:
        others = sorted({o for o in occupied.values() if o != name})
        raise RouteError(f'goals[0]: no path on the map from cell {start} to cell {target}'
                         + (f' (around {", ".join(others)})' if others else ''))
    corners = [path[i] for i in range(1, len(path) - 1)
               if (path[i][0] - path[i - 1][0], path[i][1] - path[i - 1][1])
               != (path[i + 1][0] - path[i][0], path[i + 1][1] - path[i][1])]
    return fits.path_to_world(corners) + [(float(goal[0]), float(goal[1]))]
