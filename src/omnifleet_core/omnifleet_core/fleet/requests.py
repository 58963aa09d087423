"""Checks of a FleetMove request before it is accepted: the reason names the field and the problem."""
from __future__ import annotations

import math
from typing import Mapping, Sequence

from omnifleet_core.planning import Grid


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
    if len(goals) != len(robots):
        return (f'goals: {len(goals)} goal(s) for {len(robots)} robot(s); give one goal per robot, '
                f'in the same order')
    seen: dict[str, int] = {}
    for i, name in enumerate(robots):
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
    size = f'{fits.width * fits.cell_size_m:g} x {fits.height * fits.cell_size_m:g} m'
    for i, (x, y, theta) in enumerate(goals):
        for field, value in (('x', x), ('y', y), ('theta', theta)):
            if not math.isfinite(value):
                return f'goals[{i}].{field}: not a finite number ({value})'
        try:
            cell = fits.world_to_cell(x, y)
        except ValueError:
            return f'goals[{i}]: ({x:g}, {y:g}) m is outside the map ({size})'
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
