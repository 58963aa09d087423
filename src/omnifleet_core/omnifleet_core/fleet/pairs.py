"""Coupled pairs in the fleet's plans: a docked pair is one agent that covers several cells.

A pair is planned on its reference cell (the cell of its reference point, midway between the two
members), but it covers the cells its two members' discs overlap: ``pair_cells`` gives them, as
offsets from the reference cell, for the pair at a cell centre with a given heading (the union over
the headings it takes in a mission, since it may turn at its goal). On the default 0.5 m grid a pair
of two 0.15 m robots 0.30 m apart covers its cell and the two neighbours along its long axis, so it
travels along aisles that run along that axis and never turns into a 1-cell aisle across it.

``FootprintPlanner`` plans a mission of single robots and pairs with the fleet's ordinary planner:
each pair first, alone, on the cells where all its covered cells are free (the others' start and
goal cells, and earlier pairs' swept cells, are obstacles); then the single robots together, with
every cell the pairs cover anywhere on their paths blocked. Conservative (a robot waits for no pair:
it keeps out of the pair's whole swept area), but collision-free with the single-cell planners.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from omnifleet_core.geometry import Pose2D
from omnifleet_core.planning import Grid
from omnifleet_core.planning.errors import PlanningError, Problem

Cell = tuple[int, int]


def pair_cells(member_offsets: Sequence[Pose2D], member_radius_m: float, headings_rad: Iterable[float],
               cell_size_m: float) -> frozenset[Cell]:
    """Cell offsets (dcol, drow) covered by the members' discs (``member_offsets``: positions in the
    pair frame [m]) with the pair's reference point at a cell centre, for each of ``headings_rad``
    (map frame). Rows grow with y, like the grid's rows. Touching a cell's edge does not cover it."""
    s = cell_size_m
    out: set[Cell] = set()
    for theta in headings_rad:
        c, sn = math.cos(theta), math.sin(theta)
        for m in member_offsets:
            mx, my = c * m.x - sn * m.y, sn * m.x + c * m.y
            r = member_radius_m - 1e-9
            reach = int(math.ceil((math.hypot(mx, my) + r) / s)) + 1
            for dr in range(-reach, reach + 1):
                for dc in range(-reach, reach + 1):
                    # Nearest point of cell (dc, dr) (centred at (dc s, dr s)) to the disc's centre.
                    nx = min(max(mx, (dc - 0.5) * s), (dc + 0.5) * s)
                    ny = min(max(my, (dr - 0.5) * s), (dr + 0.5) * s)
                    if math.hypot(nx - mx, ny - my) < r:
                        out.add((dc, dr))
    return frozenset(out)


def covered(cell: Cell, offsets: Iterable[Cell]) -> list[Cell]:
    """The cells a pair at reference ``cell`` covers."""
    return [(cell[0] + dc, cell[1] + dr) for dc, dr in offsets]


def pair_fits(grid: Grid, offsets: Iterable[Cell], blocked: Iterable[Cell] = ()) -> Grid:
    """The grid of reference cells where a pair covering ``offsets`` fits: every covered cell inside
    the map, free in ``grid`` and not in ``blocked``."""
    mask = grid.blocked.copy()
    for col, row in blocked:
        if grid.in_bounds((col, row)):
            mask[row, col] = True
    h, w = mask.shape
    out = np.zeros_like(mask)
    for dc, dr in offsets:
        shifted = np.ones_like(mask)
        rows = slice(max(0, -dr), min(h, h - dr))
        cols = slice(max(0, -dc), min(w, w - dc))
        src_rows = slice(max(0, dr), min(h, h + dr))
        src_cols = slice(max(0, dc), min(w, w + dc))
        shifted[rows, cols] = mask[src_rows, src_cols]
        out |= shifted
    return Grid(out, cell_size_m=grid.cell_size_m, name=f'{grid.name} (pair footprint)',
                source_origin_m=grid.source_origin_m)


@dataclass(frozen=True)
class PairFootprint:
    """A pair agent for planning: its name and the cell offsets it covers."""

    name: str
    offsets: frozenset[Cell]


class FootprintPlanner:
    """A ``FleetExecution`` planner for missions with coupled pairs (see the module docstring).

    ``fits``: the grid single robots fit in; ``grid``: the map itself (a pair's fit is computed from
    its covered cells); ``base(grid) -> planner``: the fleet's planner factory (e.g.
    ``lambda g: grid_planner(g, 'auto', 5.0)``); ``pairs``: footprints by agent name. Before each
    call, ``FleetExecution`` names the agents being planned (``bind_agents``).
    """

    def __init__(self, fits: Grid, grid: Grid, base, pairs: Sequence[PairFootprint]):
        self.fits = fits
        self.grid = grid
        self.base = base
        self.pairs = {p.name: p for p in pairs}
        self._names: list[str] = []

    def bind_agents(self, names: Sequence[str]) -> None:
        self._names = list(names)

    def add(self, pair: PairFootprint) -> None:
        """A pair joins (a goal merged into the running plan); a pair already known covers the
        union of its old and new footprints (its path so far was planned on the old one)."""
        old = self.pairs.get(pair.name)
        self.pairs[pair.name] = pair if old is None else PairFootprint(
            pair.name, old.offsets | pair.offsets)

    def __call__(self, starts: list[Cell], goals: list[Cell], blocked: set[Cell]) -> list[list[Cell]]:
        names = self._names if len(self._names) == len(starts) else [''] * len(starts)
        pair_idx = [i for i, n in enumerate(names) if n in self.pairs]
        single_idx = [i for i, n in enumerate(names) if n not in self.pairs]
        if not pair_idx:
            return self.base(self.fits)(starts, goals, blocked)
        paths: dict[int, list[Cell]] = {}
        swept: set[Cell] = set()
        others = {starts[i] for i in single_idx} | {goals[i] for i in single_idx}
        for i in pair_idx:
            offsets = self.pairs[names[i]].offsets
            fits = pair_fits(self.grid, offsets, set(blocked) | others | swept)
            for what, cell in (('start', starts[i]), ('goal', goals[i])):
                if not fits.in_bounds(cell) or fits.blocked[cell[1], cell[0]]:
                    raise PlanningError(
                        Problem.GOAL_ON_OBSTACLE if what == 'goal' else Problem.START_ON_OBSTACLE, i,
                        f'{names[i]} does not fit at its {what} cell {cell}: the cells it covers '
                        f'there ({sorted(covered(cell, offsets))}) are not all free')
            try:
                path = self.base(fits)([starts[i]], [goals[i]], set())[0]
            except (PlanningError, RuntimeError) as exc:
                raise self._explain(i, names, starts, goals, single_idx, blocked, swept, exc) from exc
            paths[i] = path
            for cell in path:
                swept.update(covered(cell, offsets))
        for i in single_idx:
            for what, cell in (('start', starts[i]), ('goal', goals[i])):
                if cell in swept:
                    raise PlanningError(
                        Problem.GOAL_ON_OBSTACLE if what == 'goal' else Problem.START_ON_OBSTACLE, i,
                        f'{names[i]}\'s {what} cell {cell} is on the way of '
                        f'{", ".join(names[j] for j in pair_idx)}')
        if single_idx:
            rest = self.base(self.fits)([starts[i] for i in single_idx], [goals[i] for i in single_idx],
                                        set(blocked) | swept)
            for i, p in zip(single_idx, rest):
                paths[i] = p
        return [paths[i] for i in range(len(starts))]

    def _explain(self, i, names, starts, goals, single_idx, blocked, swept, exc) -> PlanningError:
        """Why pair ``i`` has no path: the robots whose cells stand in its way, if that is why."""
        offsets = self.pairs[names[i]].offsets
        try:
            free = pair_fits(self.grid, offsets, set(blocked) | swept)
            path = self.base(free)([starts[i]], [goals[i]], set())[0]
        except (PlanningError, RuntimeError):
            return exc if isinstance(exc, PlanningError) else PlanningError(
                Problem.GOAL_UNREACHABLE, i, str(exc))
        way = {c for cell in path for c in covered(cell, offsets)}
        in_way = [names[j] for j in single_idx if starts[j] in way or goals[j] in way]
        return PlanningError(Problem.GOAL_UNREACHABLE, i,
                             f'{names[i]} has no way to {goals[i]}: '
                             f'{", ".join(in_way) or "other robots"} stand(s) in it or are sent '
                             f'there (a pair plans around the others\' start and goal cells)')


def footprint_violations(grid: Grid, paths: Sequence[Sequence[Cell]],
                         covers: Sequence[Iterable[Cell] | None], limit: int = 5) -> list[str]:
    """What is wrong with a plan of agents that cover several cells (empty if nothing): ``paths``
    of reference cells, one per timestep (an agent stays at its last cell after it); ``covers[i]``
    the offsets agent i covers (None: its cell only; empty: none). Every covered cell is inside ``grid`` (the
    map) and free; no cell is covered by two agents at one timestep; no two agents each move into
    cells the other covered the step before (they would pass through each other). Written apart
    from the planners (the merge checks its result with it)."""
    out: list[str] = []
    offsets = [((0, 0),) if c is None else tuple(c) for c in covers]
    cells = [[(int(p[0]), int(p[1])) for p in path] for path in paths]

    def at(i: int, t: int) -> frozenset[Cell]:
        col, row = cells[i][min(t, len(cells[i]) - 1)]
        return frozenset((col + dc, row + dr) for dc, dr in offsets[i])

    horizon = max((len(c) for c in cells), default=0)
    for t in range(horizon):
        owner: dict[Cell, int] = {}
        for i in range(len(cells)):
            for c in at(i, t):
                if len(offsets[i]) > 1 and not grid.is_free(c):
                    out.append(f'agent {i}: t={t}: it covers cell {c}, which is not a free map cell')
                elif c in owner:
                    out.append(f'agents {owner[c]} and {i} both cover {c} at t={t}')
                else:
                    owner[c] = i
                if len(out) >= limit:
                    return out
        if t + 1 >= horizon:
            break
        moving = [i for i in range(len(cells)) if at(i, t) != at(i, t + 1)]
        for k, i in enumerate(moving):
            for j in moving[k + 1:]:
                if at(i, t + 1) & at(j, t) and at(j, t + 1) & at(i, t):
                    out.append(f'agents {i} and {j} pass through each other at t={t}->{t + 1}')
                    if len(out) >= limit:
                        return out
    return out
