"""The action dependency graph: construction, and safety + liveness under random delays (property)."""
from __future__ import annotations

import random

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from omnifleet_core.fleet import AdgState, DependencyGraph, grid_planner, moves_from_path
from omnifleet_core.planning import Grid, plan_paths


def test_moves_drop_waits():
    moves = moves_from_path(0, [(0, 0), (0, 0), (1, 0), (1, 0), (1, 1)])
    assert [(m.start, m.goal, m.time) for m in moves] == [((0, 0), (1, 0), 1), ((1, 0), (1, 1), 3)]


def test_follower_waits_for_the_leader_to_leave():
    # Robot 0 leads along a row; robot 1 follows one cell behind (a following move in the plan).
    lead = [(1, 0), (2, 0), (3, 0)]
    follow = [(0, 0), (1, 0), (2, 0)]
    graph = DependencyGraph.from_paths([lead, follow])
    # Robot 1's first move enters (1, 0), which robot 0 leaves with its first move: a dependency.
    assert graph.depends_on[1][0] == ((0, 0),)
    assert graph.depends_on[1][1] == ((0, 1),)
    assert graph.depends_on[0] == [(), ()]
    state = AdgState(graph)
    assert state.horizon(0) == 2 and state.horizon(1) == 0
    state.complete(0, 1)
    assert state.horizon(1) == 1
    with pytest.raises(ValueError, match='before its dependencies'):
        state.complete(1, 2)


def test_swap_through_a_pocket_orders_the_robots():
    # A corridor with a pocket above cell (1, 1): robot 0 goes left to right, robot 1 right to left.
    grid = Grid(np.array([[True, False, True, True],
                          [False, False, False, False]]), cell_size_m=0.5)
    result = plan_paths(grid, [(0, 1), (3, 1)], [(3, 1), (0, 1)], algorithm='sipp', time_limit_s=5)
    assert result.solved
    graph = DependencyGraph.from_paths(result.paths)
    assert graph.edge_count() >= 2
    _run_with_random_delays(graph, random.Random(1))


def _run_with_random_delays(graph: DependencyGraph, rng: random.Random, stall: float = 0.6):
    """Execute with random delays; check no cell is ever held by two agents and everyone finishes.

    An agent holds its cell, and while moving, both the cell it leaves and the one it enters."""
    state = AdgState(graph)
    n = graph.agent_count
    moving = [False] * n
    for _ in range(10_000):
        if state.all_done():
            return
        held: dict = {}
        for i in range(n):
            cells = {state.cell(i)}
            if moving[i]:
                cells.add(state.next_cell(i))
            for c in cells:
                assert c not in held, f'agents {held[c]} and {i} both hold cell {c}'
                held[c] = i
        i = rng.randrange(n)
        if rng.random() < stall:
            continue
        if moving[i]:
            state.complete(i, state.completed[i] + 1)
            moving[i] = False
        elif state.horizon(i) > state.completed[i]:
            moving[i] = True
    pytest.fail('execution did not finish: deadlock')


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), agents=st.integers(2, 8), density=st.floats(0.0, 0.25))
def test_random_plans_execute_safely_under_random_delays(seed, agents, density):
    rng = np.random.default_rng(seed)
    blocked = rng.random((6, 7)) < density
    grid = Grid(blocked, cell_size_m=0.5)
    free = [(c, r) for r in range(6) for c in range(7) if not blocked[r, c]]
    if len(free) < 2 * agents:
        return
    picks = rng.permutation(len(free))
    starts = [free[k] for k in picks[:agents]]
    goals = [free[k] for k in picks[agents:2 * agents]]
    try:
        result = plan_paths(grid, starts, goals, algorithm='auto', time_limit_s=2.0, seed=seed)
    except ValueError:
        return        # an unreachable goal: nothing to execute
    if not result.solved:
        return
    graph = DependencyGraph.from_paths(result.paths)
    assert [graph.goal_cell(i) for i in range(agents)] == goals
    if graph.find_cycle() is not None:
        # A rotation: grid_planner replaces such plans; the replacement must execute.
        try:
            paths = grid_planner(grid, 'auto', 2.0, seed)(starts, goals, set())
        except RuntimeError:
            return
        graph = DependencyGraph.from_paths(paths)
        assert graph.find_cycle() is None
    _run_with_random_delays(graph, random.Random(seed))


def test_a_rotation_is_a_dependency_cycle_and_the_planner_replaces_it():
    # Four robots on a 2 x 2 block of cells, all moving one step clockwise at once: a valid MAPF
    # step (no vertex or swap conflict) that robots cannot execute one at a time.
    rotation = [[(0, 0), (1, 0)], [(1, 0), (1, 1)], [(1, 1), (0, 1)], [(0, 1), (0, 0)]]
    graph = DependencyGraph.from_paths(rotation)
    cycle = graph.find_cycle()
    assert cycle is not None and sorted(a for a, _ in cycle) == [0, 1, 2, 3]
    state = AdgState(graph)
    assert state.deadlocked()
    assert DependencyGraph.from_paths([[(0, 0), (1, 0)], [(1, 0), (2, 0)]]).find_cycle() is None
    # The planners return exactly this rotation for the request; grid_planner never hands it on.
    grid = Grid(np.zeros((3, 3), dtype=bool), cell_size_m=0.5)
    with pytest.raises(RuntimeError, match='rotating in a closed loop'):
        grid_planner(grid, 'auto', 1.0)([(0, 0), (1, 0), (1, 1), (0, 1)],
                                        [(1, 0), (1, 1), (0, 1), (0, 0)], set())
