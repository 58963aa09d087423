"""Multi-robot planners: every plan checked by the independent validator; the incomplete case; errors."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifleet_core.planning import (Grid, PlanningError, Problem, check_plan, parse_movingai_map,
                                     plan_paths, plan_violations, sum_of_costs_lower_bound, trim_path)

ALGORITHMS = ['paper', 'sipp', 'lacam', 'auto']


@st.composite
def instance(draw):
    w = draw(st.integers(3, 10))
    h = draw(st.integers(3, 10))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    blocked = rng.random((h, w)) < draw(st.floats(0.0, 0.3))
    # keep only the largest connected part free so every goal is reachable
    grid = Grid(blocked)
    from omnifleet_core.planning import connected_components
    labels = np.array(connected_components(grid)).reshape(h, w)
    if (labels >= 0).sum() < 2:
        blocked = np.zeros((h, w), dtype=bool)
        labels = np.zeros((h, w), dtype=int)
    biggest = np.bincount(labels[labels >= 0]).argmax()
    blocked = labels != biggest
    free = [(int(c), int(r)) for r, c in np.argwhere(~blocked)]
    n = draw(st.integers(1, max(1, min(8, len(free) // 3))))
    order = rng.permutation(len(free))
    starts = [free[k] for k in order[:n]]
    goals = [free[k] for k in rng.permutation(len(free))[:n]]
    return Grid(blocked), starts, goals


@settings(max_examples=60, deadline=None)
@given(instance(), st.sampled_from(ALGORITHMS))
def test_every_plan_is_valid(case, algorithm):
    grid, starts, goals = case
    result = plan_paths(grid, starts, goals, algorithm=algorithm, time_limit_s=2.0)
    if not result.solved:
        assert result.paths == [] and result.message
        return
    assert plan_violations(grid, starts, goals, result.paths) == []
    lb = sum_of_costs_lower_bound(grid, starts, goals)
    assert result.sum_of_costs >= lb
    assert result.sum_of_costs == sum(len(p) - 1 for p in result.paths)
    assert result.makespan == max(len(p) - 1 for p in result.paths)


def test_single_robot_is_shortest():
    grid = parse_movingai_map('type octile\nheight 3\nwidth 5\nmap\n.....\n.@@@.\n.....\n')
    for algorithm in ALGORITHMS:
        result = plan_paths(grid, [(0, 1)], [(4, 1)], algorithm=algorithm)
        assert result.solved and result.sum_of_costs == 6


def test_head_on_corridor_needs_a_passing_place():
    # two robots swap ends of a corridor with one side pocket at (3, 0), near robot 1's start
    grid = parse_movingai_map('type octile\nheight 2\nwidth 5\nmap\n@@@.@\n.....\n')
    starts, goals = [(0, 1), (4, 1)], [(4, 1), (0, 1)]
    for algorithm in ALGORITHMS:
        result = plan_paths(grid, starts, goals, algorithm=algorithm, time_limit_s=5)
        assert result.solved, algorithm
        check_plan(grid, starts, goals, result.paths)
        assert result.sum_of_costs >= 8 + 2   # someone steps into the pocket and back


WALLED_IN = 'type octile\nheight 3\nwidth 6\nmap\n@@@...\n......\n@@@...\n'


def test_paper_order_walls_in_a_robot_and_restarts_solve_it():
    # robot 0 is one step from its goal (1, 1) in the dead-end corridor, so the paper plans it first;
    # parked there, it walls in robot 1 at the corridor's end (0, 1).
    grid = parse_movingai_map(WALLED_IN)
    starts, goals = [(2, 1), (0, 1)], [(1, 1), (5, 0)]
    paper = plan_paths(grid, starts, goals, algorithm='paper', time_limit_s=5)
    assert not paper.solved and 'robot 1' in paper.message
    ours = plan_paths(grid, starts, goals, algorithm='sipp', time_limit_s=5)
    assert ours.solved and ours.stats['restarts'] >= 1
    check_plan(grid, starts, goals, ours.paths)
    for algorithm in ('lacam', 'auto'):
        other = plan_paths(grid, starts, goals, algorithm=algorithm, time_limit_s=5)
        assert other.solved, algorithm
        check_plan(grid, starts, goals, other.paths)


def test_robot_stays_at_goal_blocks_later_robots():
    # robot 0 parks at (1, 0) at t=1; robot 1 must not pass through it afterwards: it goes around
    grid = parse_movingai_map('type octile\nheight 2\nwidth 3\nmap\n...\n...\n')
    starts, goals = [(0, 0), (2, 1)], [(1, 0), (0, 0)]
    for algorithm in ALGORITHMS:
        result = plan_paths(grid, starts, goals, algorithm=algorithm)
        assert result.solved, algorithm
        check_plan(grid, starts, goals, result.paths)


OPEN = parse_movingai_map('type octile\nheight 3\nwidth 4\nmap\n....\n.@..\n..@.\n')
ISLAND = parse_movingai_map('type octile\nheight 3\nwidth 4\nmap\n..@.\n.@..\n@...\n')


@pytest.mark.parametrize('grid,starts,goals,problem,robot', [
    (OPEN, [(0, 0), (9, 0)], [(3, 0), (0, 2)], Problem.START_OUTSIDE_MAP, 1),
    (OPEN, [(0, 0)], [(0, -1)], Problem.GOAL_OUTSIDE_MAP, 0),
    (OPEN, [(1, 1)], [(0, 0)], Problem.START_ON_OBSTACLE, 0),
    (OPEN, [(0, 0), (3, 0)], [(3, 2), (2, 2)], Problem.GOAL_ON_OBSTACLE, 1),
    (OPEN, [(0, 0), (0, 0)], [(3, 0), (3, 1)], Problem.DUPLICATE_START, 1),
    (OPEN, [(0, 0), (3, 0), (0, 2)], [(3, 1), (0, 1), (3, 1)], Problem.DUPLICATE_GOAL, 2),
    (ISLAND, [(3, 2), (0, 0)], [(3, 0), (3, 1)], Problem.GOAL_UNREACHABLE, 1),
    (OPEN, [(0, 0)], [], Problem.BAD_REQUEST, None),
    (OPEN, [(0.5, 0)], [(1, 0)], Problem.BAD_REQUEST, 0),
])
@pytest.mark.parametrize('algorithm', ALGORITHMS)
def test_bad_input_names_robot_and_problem(grid, starts, goals, problem, robot, algorithm):
    with pytest.raises(PlanningError) as err:
        plan_paths(grid, starts, goals, algorithm=algorithm, time_limit_s=1)
    assert err.value.problem is problem
    assert err.value.robot == robot
    if robot is not None:
        assert str(err.value).startswith(f'robot {robot}: ')


def test_unknown_algorithm_and_bad_time_limit():
    with pytest.raises(PlanningError, match="algorithm 'magic' unknown"):
        plan_paths(OPEN, [(0, 0)], [(3, 0)], algorithm='magic')
    for bad in (0, -1, float('inf'), float('nan')):
        with pytest.raises(PlanningError, match='time_limit_s must be a finite number > 0'):
            plan_paths(OPEN, [(0, 0)], [(3, 0)], time_limit_s=bad)
    with pytest.raises(PlanningError, match='refine_time_s must be >= 0'):
        plan_paths(OPEN, [(0, 0)], [(3, 0)], refine_time_s=-1)


def test_time_limit_is_respected_on_a_hard_instance():
    # a 40 x 40 open grid, 150 robots, a tiny limit: returns quickly, solved or not, never hangs
    grid = Grid(np.zeros((40, 40), dtype=bool))
    rng = np.random.default_rng(0)
    cells = [(int(i % 40), int(i // 40)) for i in rng.permutation(1600)]
    starts, goals = cells[:150], cells[150:300]
    for algorithm in ALGORITHMS:
        result = plan_paths(grid, starts, goals, algorithm=algorithm, time_limit_s=0.05)
        assert result.runtime_s < 0.05 + 0.5
        if result.solved:
            check_plan(grid, starts, goals, result.paths)


def test_lacam_solves_dense_instance_that_the_paper_cannot():
    # a 4 x 4 open grid with 13 robots (3 free cells): robots must shuffle around each other
    grid = Grid(np.zeros((4, 4), dtype=bool))
    cells = [(x, y) for y in range(4) for x in range(4)]
    starts = cells[:13]
    goals = [cells[(k + 5) % 16] for k in range(13)]
    assert not plan_paths(grid, starts, goals, algorithm='paper', time_limit_s=5).solved
    result = plan_paths(grid, starts, goals, algorithm='lacam', time_limit_s=5)
    assert result.solved
    check_plan(grid, starts, goals, result.paths)


def test_lns_refinement_keeps_plan_valid_and_never_worse():
    rng = np.random.default_rng(7)
    blocked = rng.random((14, 14)) < 0.15
    grid = Grid(blocked)
    from omnifleet_core.planning import connected_components
    labels = np.array(connected_components(grid)).reshape(blocked.shape)
    biggest = np.bincount(labels[labels >= 0]).argmax()
    free = [(int(c), int(r)) for r, c in np.argwhere(labels == biggest)]
    order = rng.permutation(len(free))
    starts = [free[k] for k in order[:40]]
    goals = [free[k] for k in order[40:80]]
    # the pure-Python LaCAM's first plan is loose; LNS (what plan_paths runs after sipp and paper)
    from omnifleet_core.planning.clock import now
    from omnifleet_core.planning.lacam import plan_lacam
    from omnifleet_core.planning.lns import improve_plan
    first = [trim_path(p, g) for p, g in zip(plan_lacam(grid, starts, goals, deadline=now() + 5), goals)]
    stats = {}
    refined = improve_plan(grid, starts, goals, first, now() + 0.5, stats=stats)
    check_plan(grid, starts, goals, refined)
    cost = sum(len(p) - 1 for p in refined)
    assert cost < sum(len(p) - 1 for p in first)
    assert cost >= sum_of_costs_lower_bound(grid, starts, goals)
    assert stats['lns_accepted'] >= 1


def test_distance_prefetch_stops_at_deadline():
    from omnifleet_core.planning import DistanceCache
    grid = Grid(np.zeros((30, 30), dtype=bool))
    cache = DistanceCache(grid)
    goals = [(x, y) for x in range(30) for y in range(3)]
    assert cache.prefetch(goals, deadline=0.0) is False   # deadline long passed: nothing computed
    assert cache.prefetch(goals[:5]) is True
    assert cache.to((0, 0))[grid.index((3, 4))] == 7


def test_lacam_proves_an_instance_unsolvable():
    # two robots swapping the ends of a corridor with no room to pass: no plan exists
    grid = parse_movingai_map('type octile\nheight 1\nwidth 4\nmap\n....\n')
    result = plan_paths(grid, [(0, 0), (3, 0)], [(3, 0), (0, 0)], algorithm='lacam', time_limit_s=5)
    assert not result.solved
    assert result.runtime_s < 1.0
    assert 'no plan exists' in result.message


def test_distance_cache_reuse_between_calls():
    from omnifleet_core.planning import DistanceCache
    grid = parse_movingai_map(WALLED_IN)
    cache = DistanceCache(grid)
    starts, goals = [(2, 1), (0, 1)], [(1, 1), (5, 0)]
    a = plan_paths(grid, starts, goals, algorithm='sipp', distance_cache=cache)
    b = plan_paths(grid, starts, goals, algorithm='sipp', distance_cache=cache)
    assert a.solved and b.paths == a.paths
    with pytest.raises(PlanningError, match='another grid'):
        plan_paths(parse_movingai_map(WALLED_IN), starts, goals, distance_cache=cache)


def test_time_limit_follows_the_given_clock():
    ticks = iter(range(0, 10**6, 5))   # a clock that jumps 5 s at every reading
    grid = Grid(np.zeros((20, 20), dtype=bool))
    starts = [(x, 0) for x in range(20)]
    goals = [(19 - x, 19) for x in range(20)]
    result = plan_paths(grid, starts, goals, algorithm='sipp', time_limit_s=1.0, clock=lambda: next(ticks))
    assert not result.solved and 'time limit of 1 s' in result.message
    assert result.runtime_s >= 5
    normal = plan_paths(grid, starts, goals, algorithm='sipp', time_limit_s=5.0)
    assert normal.solved   # the default clock is untouched by the call above


@settings(max_examples=60, deadline=None)
@given(instance())
def test_sipp_arrival_is_optimal_like_space_time_astar(case):
    """SIPP (safe intervals) and the paper's space-time A* solve the same single-robot problem around
    the same reservations; both are optimal, so the arrival times must agree."""
    from omnifleet_core.planning import DistanceCache
    from omnifleet_core.planning.prioritized import space_time_astar
    from omnifleet_core.planning.reservations import ReservationTable
    from omnifleet_core.planning.sipp import sipp_search
    grid, starts, goals = case
    table = grid.neighbour_table()
    cache = DistanceCache(grid)
    reservations = ReservationTable()
    for s, g in zip(starts, goals):
        a = sipp_search(table, reservations, grid.index(s), grid.index(g), cache.to(g), deadline=1e18)
        b = space_time_astar(grid, reservations, s, g, deadline=1e18)
        assert (a is None) == (b is None)
        if a is None:
            return
        assert len(a) == len(b)
        reservations.add_path(a)
