"""Single-robot A* as in the seed report (section 4.3.4, Algorithm 1).

4-connected moves of cost 1, the Manhattan distance as heuristic (admissible and consistent on a
4-connected grid, so the first time the goal is taken from the open list its path is shortest),
obstacles never expanded. The open list is a binary heap (``heapq``) with lazy deletion: no scan for
the smallest f. Ties on f go to the larger g (deeper nodes first), which keeps the search narrow.
"""
from __future__ import annotations

import heapq

from .grid import Cell, Grid


def manhattan(a: Cell, b: Cell) -> int:
    """|dx| + |dy| in cells."""
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def astar(grid: Grid, start: Cell, goal: Cell) -> list[Cell] | None:
    """A shortest 4-connected path ``[start, ..., goal]`` avoiding blocked cells, or None if none exists.

    ``start`` and ``goal`` must be free cells inside the grid (ValueError otherwise).
    """
    for what, cell in (('start', start), ('goal', goal)):
        if not grid.is_free(cell):
            raise ValueError(f'{what} {cell} is outside the map or blocked')
    w = grid.width
    table = grid.neighbour_table()
    s, t = grid.index(start), grid.index(goal)
    gx, gy = goal
    g_cost = {s: 0}
    parent = {s: -1}
    closed = set()
    heap = [(manhattan(start, goal), 0, s)]
    push, pop = heapq.heappush, heapq.heappop
    while heap:
        _f, neg_g, u = pop(heap)
        if u in closed:
            continue
        if u == t:
            path = []
            while u >= 0:
                path.append((u % w, u // w))
                u = parent[u]
            return path[::-1]
        closed.add(u)
        g_next = -neg_g + 1
        for v in table[u]:
            if v in closed:
                continue
            if g_next < g_cost.get(v, 1 << 60):
                g_cost[v] = g_next
                parent[v] = u
                row, col = divmod(v, w)
                push(heap, (g_next + abs(col - gx) + abs(row - gy), -g_next, v))
    return None
