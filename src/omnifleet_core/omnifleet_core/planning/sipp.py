"""Safe-interval path planning (SIPP) and prioritized planning with priority restarts.

Low level: SIPP (Phillips and Likhachev, "SIPP: Safe Interval Path Planning for Dynamic Environments",
ICRA 2011) for unit-time 4-connected moves. A search state is a cell and one of its safe intervals
(a maximal time range in which no planned robot is there); its g value is the earliest arrival time.
Waiting is implicit inside an interval, so the search does not grow with time. The heuristic is the
exact BFS distance to the goal. The goal is accepted only in its last safe interval (the one that never
closes), so the robot can stay there for ever.

High level: prioritized planning (robots planned one after the other around the reservations of the
robots before them), first in the paper's order (Euclidean distance to the goal, closest first). The
robots that cannot be planned (no path, or a search that exceeds its expansion budget) are collected
over the whole pass; they then move to the front of the order and planning restarts; every fourth
restart the rest of the order is shuffled (seeded). This repeats until a plan is found or the time
limit is hit (Bennewitz et al. 2002 search over priority orders; Ma et al. 2019 on priority choice).
"""
from __future__ import annotations

import bisect
import heapq
import math
import random

from .clock import now
from .distance import DistanceCache, exact_heuristic_affordable
from .grid import Cell, Grid
from .reservations import INFINITY, PlanningTimeout, ReservationTable


def sipp_search(table: list[tuple[int, ...]], reservations: ReservationTable, start: int, goal: int,
                heuristic, deadline: float, max_expansions: int | None = None) -> list[int] | None:
    """Earliest-arrival path (flat indices, one per timestep, waits included) from ``start`` at t=0 to
    ``goal``, parked there for ever, avoiding ``reservations``; None if none exists, or if
    ``max_expansions`` states were expanded without reaching the goal (a failing search is the
    expensive case: it explores everything reachable).

    Raises :class:`PlanningTimeout` once :func:`clock.now` passes ``deadline``.
    """
    limit = max_expansions if max_expansions is not None else INFINITY
    intervals_of = reservations.safe_intervals
    cached = reservations._intervals
    edges = reservations.edges
    start_k = reservations.interval_index(start, 0)
    if start_k < 0:
        return None
    h0 = heuristic[start]
    if h0 < 0:
        return None
    goal_intervals = intervals_of(goal)
    if not goal_intervals or goal_intervals[-1][1] < INFINITY:
        return None
    park_from = goal_intervals[-1][0]  # no arrival for good before this: f = max(g + h, park_from)
    stride = len(table)  # state key = interval index * cells + cell
    skey = start_k * stride + start
    best: dict[int, int] = {skey: 0}
    parent: dict[int, int] = {skey: -1}
    # state -> arrival it was expanded with. With f = max(g + h, park_from) two arrivals at one state
    # can tie on f; a state reached again earlier than it was expanded is expanded again, so every
    # state is finally expanded with its earliest arrival (SIPP's optimality and completeness).
    closed: dict[int, int] = {}
    heap = [(max(h0, park_from), 0, start, start_k)]   # (f, -arrival, cell, interval): ties go deeper
    pop, push = heapq.heappop, heapq.heappush
    counter = 0
    while heap:
        _f, neg_t, u, k = pop(heap)
        key = k * stride + u
        t = -neg_t
        if t > best[key] or closed.get(key, INFINITY) <= t:
            continue  # a stale entry: this state has a better one
        closed[key] = t
        counter += 1
        if counter & 511 == 0:
            if now() > deadline:
                raise PlanningTimeout
            if counter > limit:
                return None
        iu = cached.get(u) or intervals_of(u)
        u_end = iu[k][1]
        if u == goal and u_end >= INFINITY:
            return _unroll(parent, best, key, stride)
        earliest = t + 1
        latest = u_end + 1 if u_end < INFINITY else INFINITY
        for v in table[u]:
            iv = cached.get(v) or intervals_of(v)
            if len(iv) == 1:
                j = 0
            else:
                j = bisect.bisect_right(iv, (earliest, INFINITY + 1)) - 1
                if j < 0 or iv[j][1] < earliest:
                    j += 1
            hv = heuristic[v]
            while j < len(iv):
                a, b = iv[j]
                if a > latest:
                    break
                arrive = a if a > earliest else earliest
                stop = b if b < latest else latest
                while arrive <= stop and (arrive - 1, v, u) in edges:
                    arrive += 1
                if arrive <= stop:
                    nkey = j * stride + v
                    if arrive < best.get(nkey, INFINITY):
                        best[nkey] = arrive
                        parent[nkey] = key
                        f = arrive + hv
                        push(heap, (f if f > park_from else park_from, -arrive, v, j))
                j += 1
    return None


def _unroll(parent, best, key, stride) -> list[int]:
    """Timestep-by-timestep path from the parent chain of SIPP states (waits expanded)."""
    chain = []
    while key >= 0:
        chain.append((key % stride, best[key]))
        key = parent[key]
    chain.reverse()
    path = [chain[0][0]]
    for (u, _tu), (v, tv) in zip(chain, chain[1:]):
        while len(path) < tv:
            path.append(u)
        path.append(v)
    return path


SEARCH_BUDGET_PER_CELL = 3
"""With restarts, a robot's SIPP search gives up after this many expansions per free cell of the map
(about three safe intervals per cell): beyond that it is almost surely walled in, and a restart with the
robot moved up is cheaper than exhausting its search space."""


def paper_priority_order(starts: list[Cell], goals: list[Cell]) -> list[int]:
    """Robot indices by Euclidean start-goal distance, closest first (seed report, Algorithm 2)."""
    return sorted(range(len(starts)), key=lambda i: (math.dist(starts[i], goals[i]), i))


def plan_prioritized_sipp(grid: Grid, starts: list[Cell], goals: list[Cell], deadline: float,
                          cache: DistanceCache | None = None, seed: int = 0, restarts: bool = True,
                          stats: dict | None = None, heuristic: str = 'auto') -> list[list[Cell]] | None:
    """Prioritized planning with SIPP and priority restarts until ``deadline`` (a :func:`clock.now` reading).

    Returns one path per robot (cells, one per timestep, ending at the goal) or None when no order
    tried before the deadline worked (or, with ``restarts`` False, when the first order fails).
    ``heuristic``: 'bfs' (exact distances), 'manhattan', or 'auto' (bfs if
    :func:`distance.exact_heuristic_affordable`, else manhattan).
    """
    cache = cache or DistanceCache(grid)
    if heuristic == 'auto':
        heuristic = 'bfs' if exact_heuristic_affordable(grid, len(starts)) else 'manhattan'
    if heuristic == 'bfs':
        if not cache.prefetch(goals, deadline):
            return None
        h_of = cache.to
    elif heuristic == 'manhattan':
        h_of = cache.manhattan
    else:
        raise ValueError(f"heuristic: expected 'auto', 'bfs' or 'manhattan', got {heuristic!r}")
    table = grid.neighbour_table()
    w = grid.width
    n = len(starts)
    s_idx = [grid.index(c) for c in starts]
    g_idx = [grid.index(c) for c in goals]
    rng = random.Random(seed)
    order = paper_priority_order(starts, goals)
    stats = stats if stats is not None else {}
    stats['restarts'] = 0
    stats['heuristic'] = heuristic
    budget = SEARCH_BUDGET_PER_CELL * grid.free_cell_count if restarts else None
    attempt = 0
    while True:
        reservations = ReservationTable()
        paths: list[list[int] | None] = [None] * n
        failed: list[int] = []
        try:
            for i in order:
                if now() > deadline:
                    return None
                path = sipp_search(table, reservations, s_idx[i], g_idx[i], h_of(goals[i]), deadline, budget)
                if path is None:
                    failed.append(i)
                    if not restarts:
                        break
                    continue  # plan the others anyway: all failed robots move up together
                reservations.add_path(path)
                paths[i] = path
        except PlanningTimeout:
            return None
        if not failed:
            return [[(c % w, c // w) for c in p] for p in paths]
        stats['failed_robots'] = len(failed)
        if not restarts or now() > deadline:
            return None
        attempt += 1
        stats['restarts'] = attempt
        up = set(failed)
        rest = [i for i in order if i not in up]
        if attempt % 4 == 0:
            rng.shuffle(rest)
        order = failed + rest
