"""Breadth-first distances on the 4-connected grid: heuristics, lower bounds and reachability."""
from __future__ import annotations

from collections import deque

from .grid import Cell, Grid

UNREACHABLE = -1


def bfs_distances(grid: Grid, source: Cell) -> list[int]:
    """Number of 4-connected moves from ``source`` to every flat cell index (-1 if unreachable).

    The grid is undirected, so this is also the distance from every cell *to* ``source``.
    """
    table = grid.neighbour_table()
    dist = [UNREACHABLE] * (grid.width * grid.height)
    start = grid.index(source)
    dist[start] = 0
    queue = deque((start,))
    pop, push = queue.popleft, queue.append
    while queue:
        u = pop()
        du = dist[u] + 1
        for v in table[u]:
            if dist[v] < 0:
                dist[v] = du
                push(v)
    return dist


class DistanceCache:
    """BFS distance tables to goal cells, computed on first use and kept for the grid's lifetime."""

    def __init__(self, grid: Grid):
        self.grid = grid
        self._tables: dict[int, list[int]] = {}

    def to(self, goal: Cell) -> list[int]:
        """Distances (moves) from every flat index to ``goal``."""
        key = self.grid.index(goal)
        table = self._tables.get(key)
        if table is None:
            table = bfs_distances(self.grid, goal)
            self._tables[key] = table
        return table


def connected_components(grid: Grid) -> list[int]:
    """A component label for every flat index (-1 for blocked cells)."""
    table = grid.neighbour_table()
    label = [UNREACHABLE] * (grid.width * grid.height)
    free = (~grid.blocked.ravel()).tolist()
    current = 0
    for s in range(len(label)):
        if not free[s] or label[s] >= 0:
            continue
        label[s] = current
        stack = [s]
        while stack:
            u = stack.pop()
            for v in table[u]:
                if label[v] < 0:
                    label[v] = current
                    stack.append(v)
        current += 1
    return label


def sum_of_costs_lower_bound(grid: Grid, starts: list[Cell], goals: list[Cell],
                             cache: DistanceCache | None = None) -> int:
    """Sum over robots of the 4-connected BFS distance start -> goal (a lower bound on sum of costs)."""
    cache = cache or DistanceCache(grid)
    total = 0
    for start, goal in zip(starts, goals):
        d = cache.to(goal)[grid.index(start)]
        if d < 0:
            raise ValueError(f'goal {goal} is unreachable from start {start}')
        total += d
    return total
