"""The seed report's multi-robot planner (section 5.3, Algorithm 2), built faithfully.

Priority: robots sorted by the Euclidean distance between start and goal, closest first. Each robot
then runs A* in space-time (states are (cell, timestep); moves are the 4 neighbours or a wait, each one
timestep; Manhattan heuristic as in the paper's single-robot A*) around the paths of the robots planned
before it: a cell that a planned robot occupies at a timestep is an obstacle at that timestep (vertex
conflicts), moving against a planned robot along one edge in one step is forbidden (swap conflicts), and
a planned robot stays at its goal after arriving, so its goal is an obstacle from then on. A robot may
stop at its goal only once no planned robot passes there later. One fixed order, no restarts: if a
robot finds no path, the whole plan fails (prioritized planning is incomplete).

The search is finite: after the last reserved timestep the world no longer changes, so states later
than that are merged with the state at that timestep + 1.
"""
from __future__ import annotations

import heapq

from .clock import now
from .grid import Cell, Grid
from .reservations import PlanningTimeout, ReservationTable
from .sipp import paper_priority_order


def space_time_astar(grid: Grid, reservations: ReservationTable, start: Cell, goal: Cell,
                     deadline: float) -> list[int] | None:
    """Shortest space-time path (flat indices per timestep) from ``start`` at t=0 to ``goal``, parked
    there for ever, avoiding ``reservations``; None if there is none. Raises PlanningTimeout."""
    table = grid.neighbour_table()
    w = grid.width
    s, t_goal = grid.index(start), grid.index(goal)
    gx, gy = goal
    horizon = reservations.last_time + 1  # from here on the reservations are static
    vertex_free, edges = reservations.vertex_free, reservations.edges
    can_park = reservations.can_park
    if not vertex_free(s, 0):
        return None
    start_key = (s, 0)
    parent: dict[tuple[int, int], tuple[int, int] | None] = {start_key: None}
    arrival: dict[tuple[int, int], int] = {start_key: 0}
    closed: set[tuple[int, int]] = set()
    h0 = abs(start[0] - gx) + abs(start[1] - gy)
    heap = [(h0, 0, s, 0)]
    pop, push = heapq.heappop, heapq.heappush
    counter = 0
    while heap:
        _f, neg_t, u, tk = pop(heap)
        key = (u, tk)
        if key in closed:
            continue
        closed.add(key)
        counter += 1
        if counter & 511 == 0 and now() > deadline:
            raise PlanningTimeout
        t = arrival[key]
        if u == t_goal and can_park(u, t):
            chain = []
            while key is not None:
                chain.append(key[0])
                key = parent[key]
            return chain[::-1]
        t1 = t + 1
        k1 = t1 if t1 < horizon else horizon
        for v in (u,) + table[u]:
            if not vertex_free(v, t1) or (v != u and (t, v, u) in edges):
                continue
            nkey = (v, k1)
            if nkey in closed or nkey in arrival and arrival[nkey] <= t1:
                continue
            arrival[nkey] = t1
            parent[nkey] = key
            row, col = divmod(v, w)
            push(heap, (t1 + abs(col - gx) + abs(row - gy), -t1, v, k1))
    return None


def plan_paper_prioritized(grid: Grid, starts: list[Cell], goals: list[Cell], deadline: float,
                           stats: dict | None = None) -> list[list[Cell]] | None:
    """The paper's prioritized planner: one order (closest first), space-time A*; None if it fails."""
    w = grid.width
    reservations = ReservationTable()
    paths: list[list[int] | None] = [None] * len(starts)
    try:
        for i in paper_priority_order(starts, goals):
            if now() > deadline:
                return None
            path = space_time_astar(grid, reservations, starts[i], goals[i], deadline)
            if path is None:
                if stats is not None:
                    stats['failed_robot'] = i
                return None
            reservations.add_path(path)
            paths[i] = path
    except PlanningTimeout:
        return None
    return [[(c % w, c // w) for c in p] for p in paths]
