"""Single-robot A* against breadth-first search on random grids."""
from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifleet_core.planning import DistanceCache, Grid, astar, bfs_distances


def bfs_reference(blocked: np.ndarray, start, goal):
    """Plain BFS distance (its own implementation, not the planner's); None if unreachable."""
    h, w = blocked.shape
    dist = {start: 0}
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        if (x, y) == goal:
            return dist[(x, y)]
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if 0 <= nx < w and 0 <= ny < h and not blocked[ny, nx] and (nx, ny) not in dist:
                dist[(nx, ny)] = dist[(x, y)] + 1
                queue.append((nx, ny))
    return None


@st.composite
def grid_and_pair(draw):
    w = draw(st.integers(2, 14))
    h = draw(st.integers(2, 14))
    density = draw(st.floats(0.0, 0.45))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < density
    free = np.argwhere(~blocked)
    if len(free) < 1:
        blocked[0, 0] = False
        free = np.argwhere(~blocked)
    a = free[draw(st.integers(0, len(free) - 1))]
    b = free[draw(st.integers(0, len(free) - 1))]
    return blocked, (int(a[1]), int(a[0])), (int(b[1]), int(b[0]))


@settings(max_examples=150, deadline=None)
@given(grid_and_pair())
def test_astar_matches_bfs(case):
    blocked, start, goal = case
    grid = Grid(blocked)
    path = astar(grid, start, goal)
    expected = bfs_reference(blocked, start, goal)
    if expected is None:
        assert path is None
        return
    assert path is not None
    assert len(path) - 1 == expected
    assert path[0] == start and path[-1] == goal
    for (x0, y0), (x1, y1) in zip(path, path[1:]):
        assert abs(x0 - x1) + abs(y0 - y1) == 1
        assert not blocked[y1, x1]
    # the planners' BFS tables (pure Python and compiled, batched) agree with the reference too
    assert bfs_distances(grid, goal)[grid.index(start)] == expected
    cache = DistanceCache(grid)
    cache.prefetch([start, goal])
    assert cache.to(goal)[grid.index(start)] == expected
    assert list(cache.to(goal)) == bfs_distances(grid, goal)


def test_astar_detour_around_wall():
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[0:4, 2] = True   # wall in column 2, open at the bottom row
    path = astar(Grid(blocked), (0, 0), (4, 0))
    assert len(path) - 1 == 4 + 2 * 4
    assert (2, 4) in path
