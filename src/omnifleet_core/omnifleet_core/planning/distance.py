"""Breadth-first distances on the 4-connected grid: heuristics, lower bounds and reachability.

:class:`DistanceCache` computes its tables in the compiled core (:mod:`.native`);
:func:`bfs_distances` is the pure-Python reference the tests compare it with."""
from __future__ import annotations

import array
from collections import deque

from .clock import now
from .grid import Cell, Grid
from .native import bfs_tables, load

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


def load_compiled() -> bool:
    """Load the compiled planning core (:mod:`.native`) now, so that its import is not inside the
    first timed plan (the fleet planner at start, the benchmarks). True when loaded; raises
    :class:`.native.NativeCoreError` when it is missing or stale."""
    load()
    return True


class _CompiledBFS:
    """The same distances from the compiled core's breadth-first search."""

    def __init__(self, grid: Grid):
        self.grid = grid

    def many(self, sources: list[int]) -> list:
        # compact int32 arrays: 4 bytes a cell instead of a list of Python ints
        return [array.array('i', row.tobytes()) for row in bfs_tables(self.grid, sources)]


_BATCH_VALUES = 4_000_000
"""At most this many distances are computed in one compiled call (between two deadline checks)."""


class DistanceCache:
    """BFS distance tables to goal cells, computed on first use and kept for the cache's lifetime."""

    def __init__(self, grid: Grid):
        self.grid = grid
        self._tables: dict[int, list[int]] = {}
        self._manhattan: dict[int, array.array] = {}
        self._rows_cols = None
        self._bfs = None

    def to(self, goal: Cell):
        """Distances (moves) from every flat index to ``goal`` (a sequence of ints, -1 unreachable)."""
        key = self.grid.index(goal)
        table = self._tables.get(key)
        if table is None:
            self.prefetch([goal])
            table = self._tables[key]
        return table

    def manhattan(self, goal: Cell):
        """Manhattan distances |dx| + |dy| from every flat index to ``goal`` (cheap, admissible)."""
        import numpy as np

        key = self.grid.index(goal)
        table = self._manhattan.get(key)
        if table is None:
            if self._rows_cols is None:
                rows, cols = np.indices(self.grid.blocked.shape, dtype=np.int32)
                self._rows_cols = (rows.ravel(), cols.ravel())
            rows, cols = self._rows_cols
            values = np.abs(cols - goal[0]) + np.abs(rows - goal[1])
            table = array.array('i', values.astype(np.int32).tobytes())
            self._manhattan[key] = table
        return table

    def prefetch(self, goals: list[Cell], deadline: float | None = None) -> bool:
        """Compute the tables of all ``goals`` not known yet, in batches (faster than one by one).

        With ``deadline`` (a :func:`clock.now` reading) it stops between batches once the deadline has
        passed and returns False; True when every table is there.
        """
        keys = list(dict.fromkeys(self.grid.index(g) for g in goals if self.grid.index(g) not in self._tables))
        if not keys:
            return True
        if self._bfs is None:
            self._bfs = _CompiledBFS(self.grid)
        batch = max(1, min(16, _BATCH_VALUES // max(1, self.grid.width * self.grid.height)))
        for k in range(0, len(keys), batch):
            if deadline is not None and now() > deadline:
                return False
            chunk = keys[k:k + batch]
            for key, table in zip(chunk, self._bfs.many(chunk)):
                self._tables[key] = table
        return True


EXACT_HEURISTIC_BUDGET = 2_000_000
"""Free cells x robots up to which planners precompute exact BFS heuristics (about 0.3 s here);
above it prioritized SIPP uses Manhattan distances, whose tables cost almost nothing."""


def exact_heuristic_affordable(grid: Grid, robots: int) -> bool:
    """True if BFS tables for ``robots`` goals are cheap enough to compute up front."""
    return grid.free_cell_count * robots <= EXACT_HEURISTIC_BUDGET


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
    cache.prefetch(goals)
    total = 0
    for start, goal in zip(starts, goals):
        d = cache.to(goal)[grid.index(start)]
        if d < 0:
            raise ValueError(f'goal {goal} is unreachable from start {start}')
        total += d
    return total
