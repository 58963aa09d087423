"""Goals at any time: merge new goals into a running plan (pure Python, no ROS).

The fleet executes ONE plan (one action dependency graph, :mod:`.adg`) whatever the number of
FleetMove goals. A new goal does not stop anyone: its robots are planned around the committed
remaining paths of the robots already moving, and the merged plan becomes the new graph.

* Robots already in the plan keep their paths (their *fixed* paths), unless the new goal names them.
* A robot of the new goal that is not in the plan (idle, standing still) starts from its cell at the
  current plan step; one that is in the plan (moving for an earlier goal, or parked after one) keeps
  the action it may be in the middle of (at most one: it is between its cell and the next, as
  ``FleetExecution.cancel`` assumes too; its newer navigate goal is sent at once) and is re-planned
  from the cell where that ends (preemption).
* Each robot to plan is planned with SIPP (:func:`planning.sipp.sipp_search`) in space-time around
  the others: every fixed path is a reservation, padded by one step before and after each
  occupancy (so no new dependency joins two robots moving in the same step: no rotation cycle),
  and every cell another robot has entered or been released into is reserved from the start of
  the new robot's search until that robot plans to leave it (so no complete or released action
  gains a dependency on a new robot: a robot may already be driving into that cell, or, behind its
  schedule, have passed it while the plan still has it ahead).
* An agent that covers several cells (a coupled pair: ``covers``, fleet/pairs.py) is planned the
  same way on the cells where it fits (every covered cell free on the map), and each reservation
  is spread over the reference cells at which its footprint would touch the reserving agent's.
* The executed history is trimmed first: every step before the earliest action that is not yet
  complete is dropped (those actions are complete, their dependencies are met for ever).

The merged plan is checked before it is used: it is a valid MAPF plan by the independent validator
(:func:`planning.validate.plan_violations`), its dependency graph has no cycle, and every action that
is complete or released has all its dependencies complete. Then executing it with the ADG is
collision- and deadlock-free for any delays, across goals (docs/planning.md gives the argument).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

from omnifleet_core.planning import Grid
from omnifleet_core.planning.distance import DistanceCache
from omnifleet_core.planning.reservations import INFINITY, PlanningTimeout, ReservationTable
from omnifleet_core.planning.sipp import paper_priority_order, sipp_search
from omnifleet_core.planning.validate import plan_violations

from .adg import Cell, DependencyGraph, MoveAction, moves_from_path
from .pairs import footprint_violations, pair_fits

ONE_CELL = ((0, 0),)


class MergeError(RuntimeError):
    """A goal that cannot be merged into the running plan; ``agent`` is the index (or None)."""

    def __init__(self, message: str, agent: int | None = None):
        super().__init__(message)
        self.agent = agent


@dataclass
class Merged:
    """The merged plan: ``paths`` of the existing agents (same order), then the new ones; per agent
    the actions ``completed`` and ``released`` in the new paths; ``shift`` timesteps were trimmed
    from the front (the plan clock moves on by shift steps); ``dropped[i]`` actions of existing
    agent i went with them (all complete)."""

    paths: list[list[Cell]]
    completed: list[int]
    released: list[int]
    shift: int
    dropped: list[int]


def _cells(path: Sequence) -> list[Cell]:
    return [(int(c[0]), int(c[1])) for c in path]


def _released_times(acts: list[MoveAction], done: int, upto: int):
    """(cell, last time) of the cells an agent entered or is released into: actions done .. upto-1,
    each held until the agent's next action leaves it (or it arrives, for the last one)."""
    for k in range(done, upto):
        leave = acts[k + 1].time if k + 1 < len(acts) else acts[k].time + 1
        yield acts[k].goal, leave


def _reserve(table: ReservationTable, index, path: list[Cell], origin: int, park: bool,
             shifts=ONE_CELL, grid: Grid | None = None) -> None:
    """Reserve ``path`` (global timesteps) in ``table`` (timesteps from ``origin``), padded by one
    step either side of each occupancy; parked at its last cell for ever if ``park``. With
    ``shifts`` (offsets, for an agent that covers several cells) every cell ``path[t] + shift``
    inside ``grid`` is reserved instead (the padding rules out passing through each other)."""
    if shifts == ONE_CELL:
        if park:
            tail = path[origin:] if len(path) > origin else [path[-1]]
            table.add_path([index(c) for c in tail])
        else:
            for t in range(origin, len(path) - 1):
                if path[t + 1] != path[t]:
                    table.edges.add((t - origin, index(path[t]), index(path[t + 1])))
        for t in range(max(origin - 1, 0), len(path)):
            table.reserve(index(path[t]), (t - 1 - origin, t - origin, t + 1 - origin))
        return

    def shifted(cell: Cell):
        for dc, dr in shifts:
            c = (cell[0] + dc, cell[1] + dr)
            if grid.in_bounds(c):
                yield index(c)

    for t in range(max(origin - 1, 0), len(path)):
        for k in shifted(path[t]):
            table.reserve(k, (t - 1 - origin, t - origin, t + 1 - origin))
    if park:
        end = max(len(path) - 1 - origin, 0)
        for k in shifted(path[-1]):
            table.park[k] = min(table.park.get(k, INFINITY), end)
            table._intervals.pop(k, None)
        table.last_time = max(table.last_time, end)


def _covered(cell: Cell, offsets) -> set[Cell]:
    return {(cell[0] + dc, cell[1] + dr) for dc, dr in offsets}


def _check_late_passes(merged: list, offsets: list, completed: list, n_old: int, now_local: int,
                       label) -> None:
    """Raise MergeError if an agent of the plan, behind its schedule, has yet to enter a cell a new
    agent stands in: its action is planned before now, when the new agent was not in the plan, so
    the dependency graph would not make it wait for the new agent to leave."""
    for i in range(n_old, len(merged)):
        start = merged[i][0]
        here = _covered(start, offsets[i])
        for j in range(n_old):
            if not offsets[j]:
                continue
            for a in moves_from_path(j, merged[j])[completed[j]:]:
                if a.time >= now_local:
                    break
                if here & (_covered(a.goal, offsets[j]) - _covered(a.start, offsets[j])):
                    raise MergeError(f'{label(i)}: another robot is planned in its cell {start} '
                                     f'({label(j)}, behind its schedule, has yet to pass it)', i)


def _violations(grid: Grid, map_grid: Grid, footprints: bool, paths: list, offsets: list) -> list[str]:
    """The independent validators' findings on ``paths`` (at most 3 of each kind)."""
    present = [p for p, o in zip(paths, offsets) if o]
    problems = plan_violations(map_grid if footprints else grid, [p[0] for p in present],
                               [p[-1] for p in present], present, limit=3)
    if footprints:
        problems += footprint_violations(map_grid, paths, offsets, limit=3)
    return problems


def merge_plan(grid: Grid, paths: Sequence[Sequence[Cell]], completed: Sequence[int],
               released: Sequence[int], regoal: dict[int, Cell],
               new: Sequence[tuple[Cell, Cell]], now_step: int, static_blocked=(),
               time_limit_s: float = 2.0, names: Sequence[str] | None = None,
               covers: Sequence[Sequence[Cell] | None] | None = None,
               map_grid: Grid | None = None) -> Merged:
    """Merge goals into a running plan (see the module docstring).

    Args:
        grid: the planning grid (free cells where a robot fits).
        paths: each existing agent's path, one cell per timestep from the plan's step 0.
        completed, released: per existing agent, its actions complete and released (sent).
        regoal: existing agent index -> its new goal cell (it is re-planned from its released cells).
        new: (start cell, goal cell) of each agent to add (standing still in its start cell).
        now_step: the plan step of now (new agents start then).
        static_blocked: cells of robots outside the plan (obstacles for the robots planned now).
        time_limit_s: wall-clock bound on the planning.
        names: agent names (existing then new) for the messages.
        covers: per agent (existing then new) the cell offsets it covers, for a coupled pair
            (fleet/pairs.py); None: its cell only; empty: none (an agent that left the plan, see
            FleetExecution.retire). ``map_grid``, the map (default ``grid``), is where a pair's fit
            and its covered cells are checked.
    Raises:
        MergeError naming the agent when no merged plan was found.
    """
    deadline = time.monotonic() + time_limit_s
    n_old = len(paths)
    total = n_old + len(new)
    label = (lambda i: names[i]) if names is not None else (lambda i: f'agent {i}')
    offsets = [ONE_CELL if c is None else tuple(sorted(c))
               for c in (covers if covers is not None else [None] * total)]
    if len(offsets) != total:
        raise ValueError(f'covers: one per agent ({total}), got {len(offsets)}')
    footprints = any(o != ONE_CELL for o in offsets)
    map_grid = grid if map_grid is None else map_grid
    old = [_cells(p) for p in paths]
    acts = [moves_from_path(i, p) for i, p in enumerate(old)]
    # 1. Trim the executed history.
    cut = max(int(now_step), 0)
    for i in range(n_old):
        if completed[i] < len(acts[i]):
            cut = min(cut, acts[i][completed[i]].time)
    trimmed = [p[cut:] if len(p) > cut else [p[-1]] for p in old]
    dropped = [sum(1 for a in acts[i] if a.time < cut) for i in range(n_old)]
    comp = [completed[i] - dropped[i] for i in range(n_old)]
    rel = [max(released[i], completed[i]) - dropped[i] for i in range(n_old)]
    tacts = [moves_from_path(i, p) for i, p in enumerate(trimmed)]
    now_local = max(int(now_step) - cut, 0)
    # 2. What to plan: start cell, start time, the committed prefix, the goal.
    todo: dict[int, tuple[Cell, int, list[Cell], Cell]] = {}
    for i, goal in regoal.items():
        # A preempted robot keeps the action it may be in the middle of (it is at most between
        # its cell and the next; its newer navigate goal, sent at once, takes it no further).
        rel[i] = r = min(rel[i], comp[i] + 1)
        if r > 0:
            e, te = tacts[i][r - 1].goal, tacts[i][r - 1].time + 1
        else:
            e, te = trimmed[i][0], 0
        prefix = (trimmed[i] + [trimmed[i][-1]] * (te + 1))[:te + 1]
        todo[i] = (e, te, prefix, (int(goal[0]), int(goal[1])))
    for k, (s, g) in enumerate(new):
        s, g = (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))
        todo[n_old + k] = (s, now_local, [s] * (now_local + 1), g)
    final: list[list[Cell] | None] = [list(p) for p in trimmed] + [None] * len(new)
    for i in todo:
        final[i] = None
    # Actions each agent is released into (for the reservations): existing agents' kept actions.
    kept = {i: tacts[i] if i not in todo else tacts[i][:rel[i]] for i in range(n_old)}
    plan_grid = grid
    mask = grid.blocked.copy()
    for col, row in static_blocked:
        if grid.in_bounds((col, row)):
            mask[row, col] = True
    for i in todo:                     # (a robot of the plan is never its own obstacle)
        for c in (todo[i][0], todo[i][3]):
            for dc, dr in offsets[i]:
                cc = (c[0] + dc, c[1] + dr)
                if grid.in_bounds(cc) and not grid.blocked[cc[1], cc[0]] and mask[cc[1], cc[0]]:
                    raise MergeError(f'{label(i)}: cell {cc} is taken by a robot outside the plan', i)
    if static_blocked:
        plan_grid = Grid(mask, cell_size_m=grid.cell_size_m, name=grid.name)
    index = plan_grid.index
    w = plan_grid.width
    searches: dict[tuple, tuple] = {}   # offsets -> (neighbour table, distance cache) of its fit

    def search_grid(i: int):
        key = offsets[i]
        if key not in searches:
            g = plan_grid if key == ONE_CELL else pair_fits(map_grid, key, static_blocked)
            searches[key] = (g, g.neighbour_table(), DistanceCache(g))
        g, table_nb, cache = searches[key]
        if key != ONE_CELL:
            for what, c in (('start', todo[i][0]), ('goal', todo[i][3])):
                if not g.is_free(c):
                    raise MergeError(f'{label(i)} does not fit at its {what} cell {c} (it covers '
                                     f'{[(c[0] + dc, c[1] + dr) for dc, dr in key]} there)', i)
        return table_nb, cache

    def shifts(i: int, j: int):
        """Reference-cell offsets of agent i at which its footprint touches agent j's cell."""
        if offsets[i] == ONE_CELL and offsets[j] == ONE_CELL:
            return ONE_CELL
        return tuple(sorted({(cj[0] - ci[0], cj[1] - ci[1])
                             for ci in offsets[i] for cj in offsets[j]}))

    def plan_one(i: int) -> list[Cell] | None:
        start, origin, _prefix, goal = todo[i]
        table_nb, cache = search_grid(i)
        table = ReservationTable()
        exact_at_start = False
        for j in range(total):
            if j == i:
                continue
            sh = shifts(i, j)
            p = final[j]
            if p is not None:           # fixed, or planned already: its whole path, parked
                try:
                    _reserve(table, index, p, origin, True, sh, grid)
                except ValueError:
                    raise MergeError(f'{label(i)}: two robots would end in one cell', i) from None
                q = p[origin] if origin < len(p) else p[-1]
            else:                       # not planned yet: the part it is committed to
                q = todo[j][2]
                _reserve(table, index, q, origin, False, sh, grid)
                q = q[origin] if origin < len(q) else None
            exact_at_start |= q is not None and any((q[0] + dc, q[1] + dr) == start
                                                    for dc, dr in sh)
            if j < n_old:
                for cell, leave in _released_times(kept[j], 0, rel[j]):
                    for dc, dr in sh:
                        c = (cell[0] + dc, cell[1] + dr)
                        if grid.in_bounds(c):
                            table.reserve(index(c), range(0, leave - origin + 1))
        if exact_at_start:
            raise MergeError(f'{label(i)}: another robot is planned in its cell {start}', i)
        s = index(start)
        occupied = table.vertex.get(s)
        if occupied is not None and 0 in occupied:      # only the padding: it may leave at once
            occupied.discard(0)
            table._intervals.pop(s, None)
        h = cache.to(goal)
        found = sipp_search(table_nb, table, s, index(goal), h, deadline)
        if found is None:
            return None
        return [(c % w, c // w) for c in found]

    keys = list(todo)
    order = [keys[k] for k in paper_priority_order([todo[i][0] for i in keys],
                                                   [todo[i][3] for i in keys])]
    failed: list[int] = []
    for _attempt in range(2 * len(order) + 1):
        for i in todo:
            final[i] = None
        failed = []
        try:
            for i in order:
                path = plan_one(i)
                if path is None:
                    failed.append(i)
                    break
                final[i] = todo[i][2] + path[1:]
        except PlanningTimeout:
            raise MergeError(f'no merged plan within {time_limit_s:g} s') from None
        if not failed:
            break
        if time.monotonic() > deadline:
            break
        order = failed + [i for i in order if i not in failed]
    if failed:
        i = failed[0]
        raise MergeError(f'{label(i)}: no path to its goal {todo[i][3]} around the robots already '
                         f'moving', i)
    merged = [list(p) for p in final]
    _check_late_passes(merged, offsets, comp, n_old, now_local, label)
    # A new agent's path stands at its start from step 0, but it joined the plan only now: the
    # agents of the plan are checked over their whole paths, and every agent from now on (before
    # now, a robot of the plan may have passed the cell a new one stands in today).
    problems = _violations(grid, map_grid, footprints, merged[:n_old], offsets[:n_old])
    if not problems:
        problems = _violations(grid, map_grid, footprints,
                               [p[now_local:] if len(p) > now_local else [p[-1]] for p in merged],
                               offsets)
    if problems:
        raise MergeError('the merged plan is not valid: ' + '; '.join(problems))
    graph = DependencyGraph.from_paths(merged, offsets if footprints else None)
    if graph.find_cycle() is not None:
        raise MergeError('the merged plan has robots rotating in a closed loop (a dependency cycle)')
    done = comp + [0] * len(new)
    sent = rel + [0] * len(new)
    for i in range(total):
        for k in range(sent[i]):
            late = [(o, kk) for o, kk in graph.depends_on[i][k] if done[o] <= kk]
            if late:
                raise MergeError(f'{label(i)}: its action {k}, already released, would wait for '
                                 f'{", ".join(label(o) for o, _ in late)}', i)
    return Merged(merged, done, sent, cut, dropped)
