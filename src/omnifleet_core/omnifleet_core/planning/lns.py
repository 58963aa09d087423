"""Anytime improvement of a complete plan by large neighbourhood search (LNS).

After Li et al., "Anytime Multi-Agent Path Finding via Large Neighborhood Search", IJCAI 2021: take a
small group of robots, delete their paths, replan them one by one with SIPP (random order) around all
the other robots' paths, and keep the new paths if the group's sum of costs went down. The group is
built around a delayed robot (its cost above its BFS distance): the robots found on the cells of its
shortest path, topped up at random. Every accepted plan stays conflict-free, so the search can stop
at any moment with a valid plan.
"""
from __future__ import annotations

import random

from .clock import now
from .distance import DistanceCache
from .grid import Cell, Grid
from .reservations import PlanningTimeout, ReservationTable
from .sipp import sipp_search


def improve_plan(grid: Grid, starts: list[Cell], goals: list[Cell], paths: list[list[Cell]],
                 deadline: float, cache: DistanceCache | None = None, seed: int = 0, group_size: int = 8,
                 stats: dict | None = None) -> list[list[Cell]]:
    """A plan at most as costly as ``paths`` (each path trimmed to its final arrival), by LNS until
    ``deadline`` (a :func:`clock.now` reading) or until every robot runs on its shortest path."""
    cache = cache or DistanceCache(grid)
    table = grid.neighbour_table()
    w = grid.width
    n = len(starts)
    rng = random.Random(seed)
    s_idx = [grid.index(c) for c in starts]
    g_idx = [grid.index(c) for c in goals]
    cur = [[grid.index(c) for c in p] for p in paths]
    if not cache.prefetch(goals, deadline):
        return paths
    dists = [cache.to(g) for g in goals]
    lower = [dists[i][s_idx[i]] for i in range(n)]
    reservations = ReservationTable()
    visitors: dict[int, set[int]] = {}
    for i, p in enumerate(cur):
        reservations.add_path(p)
        for c in set(p):
            visitors.setdefault(c, set()).add(i)
    tried = accepted = 0
    group_size = max(1, min(group_size, n))
    while now() < deadline:
        delays = [len(cur[i]) - 1 - lower[i] for i in range(n)]
        delayed = [i for i in range(n) if delays[i] > 0]
        if not delayed:
            break
        tried += 1
        anchor = rng.choices(delayed, weights=[delays[i] for i in delayed])[0]
        group = {anchor}
        # robots in the way of the anchor's shortest path (greedy descent of its distance table)
        d = dists[anchor]
        c = s_idx[anchor]
        blockers: list[int] = []
        while d[c] > 0:
            c = min(table[c], key=d.__getitem__)
            blockers.extend(visitors.get(c, ()))
        rng.shuffle(blockers)
        for b in blockers:
            if len(group) >= group_size:
                break
            group.add(b)
        while len(group) < group_size:
            group.add(rng.randrange(n))
        members = list(group)
        old_cost = sum(len(cur[i]) - 1 for i in members)
        for i in members:
            reservations.remove_path(cur[i])
        rng.shuffle(members)
        new: dict[int, list[int]] = {}
        new_cost = 0
        try:
            for i in members:
                p = sipp_search(table, reservations, s_idx[i], g_idx[i], dists[i], deadline)
                if p is None:
                    break
                reservations.add_path(p)
                new[i] = p
                new_cost += len(p) - 1
                if new_cost >= old_cost:
                    break
        except PlanningTimeout:
            pass
        if len(new) == len(members) and new_cost < old_cost:
            accepted += 1
            for i in members:
                for c in set(cur[i]):
                    visitors[c].discard(i)
                cur[i] = new[i]
                for c in set(new[i]):
                    visitors.setdefault(c, set()).add(i)
        else:
            for p in new.values():
                reservations.remove_path(p)
            for i in members:
                reservations.add_path(cur[i])
    if stats is not None:
        stats['lns_iterations'] = tried
        stats['lns_accepted'] = accepted
    return [[(c % w, c // w) for c in p] for p in cur]
