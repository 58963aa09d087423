"""Space-time reservations of the robots already planned (for prioritized planning).

A planned robot occupies ``path[t]`` at timestep t and, after its last step, parks at its goal for
ever. A robot planned later must avoid those cells at those times (vertex conflicts) and must not
traverse an edge in the opposite direction at the same step (swap conflicts). Cells are flat indices
(``row * width + col``); times are integer timesteps, 0 being the start.
"""
from __future__ import annotations

import bisect

INFINITY = 1 << 40
"""A time later than any plan: the end of a safe interval that never closes."""


class PlanningTimeout(Exception):
    """Raised inside a search when the caller's deadline has passed."""


class ReservationTable:
    """Vertex, edge and parking reservations of planned robots, with per-cell safe intervals."""

    def __init__(self) -> None:
        self.vertex: dict[int, set[int]] = {}
        self.park: dict[int, int] = {}
        self.edges: set[tuple[int, int, int]] = set()
        self.last_time = 0
        self._intervals: dict[int, list[tuple[int, int]]] = {}

    def add_path(self, path: list[int]) -> None:
        """Reserve a robot's path (flat indices, one per timestep; the robot parks at path[-1])."""
        vertex, edges, cache = self.vertex, self.edges, self._intervals
        last = len(path) - 1
        for t, cell in enumerate(path[:-1]):
            vertex.setdefault(cell, set()).add(t)
            cache.pop(cell, None)
            nxt = path[t + 1]
            if nxt != cell:
                edges.add((t, cell, nxt))
        goal = path[-1]
        if goal in self.park:
            raise ValueError(f'cell {goal} is already the parking cell of another robot')
        self.park[goal] = last
        cache.pop(goal, None)
        self.last_time = max(self.last_time, last)

    def remove_path(self, path: list[int]) -> None:
        """Undo :meth:`add_path` for the same path (``last_time`` stays an upper bound)."""
        vertex, edges, cache = self.vertex, self.edges, self._intervals
        for t, cell in enumerate(path[:-1]):
            occupied = vertex.get(cell)
            if occupied is not None:
                occupied.discard(t)
                if not occupied:
                    del vertex[cell]
            cache.pop(cell, None)
            nxt = path[t + 1]
            if nxt != cell:
                edges.discard((t, cell, nxt))
        goal = path[-1]
        self.park.pop(goal, None)
        cache.pop(goal, None)

    def reserve(self, cell: int, times) -> None:
        """Reserve ``cell`` at each of ``times`` (e.g. a robot's occupancy padded by a step)."""
        times = [t for t in times if t >= 0]
        if times:
            self.vertex.setdefault(cell, set()).update(times)
            self._intervals.pop(cell, None)
            self.last_time = max(self.last_time, max(times))

    def vertex_free(self, cell: int, t: int) -> bool:
        """True if no planned robot is in ``cell`` at time ``t`` (moving or parked)."""
        park = self.park.get(cell)
        if park is not None and t >= park:
            return False
        occupied = self.vertex.get(cell)
        return occupied is None or t not in occupied

    def swap_free(self, u: int, v: int, t: int) -> bool:
        """True if moving u -> v between t and t + 1 does not swap with a planned robot moving v -> u."""
        return (t, v, u) not in self.edges

    def can_park(self, cell: int, t: int) -> bool:
        """True if a robot reaching ``cell`` at time ``t`` can stay there for ever."""
        if cell in self.park:
            return False
        occupied = self.vertex.get(cell)
        return occupied is None or max(occupied) < t

    def safe_intervals(self, cell: int) -> list[tuple[int, int]]:
        """Maximal time intervals [a, b] (inclusive; b may be INFINITY) in which ``cell`` is free."""
        cached = self._intervals.get(cell)
        if cached is not None:
            return cached
        times = sorted(self.vertex.get(cell, ()))
        park = self.park.get(cell)
        if park is not None:
            times = [t for t in times if t < park]
        out = []
        a = 0
        for t in times:
            if t > a:
                out.append((a, t - 1))
            a = t + 1
        end = INFINITY if park is None else park - 1
        if end >= a:
            out.append((a, end))
        self._intervals[cell] = out
        return out

    def interval_index(self, cell: int, t: int) -> int:
        """Index of the safe interval of ``cell`` that contains time ``t``, or -1 if t is reserved."""
        intervals = self.safe_intervals(cell)
        k = bisect.bisect_right(intervals, (t, INFINITY + 1)) - 1
        if k >= 0 and intervals[k][0] <= t <= intervals[k][1]:
            return k
        return -1
