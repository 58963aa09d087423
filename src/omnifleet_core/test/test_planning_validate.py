"""The independent plan validator catches each kind of broken plan."""
from omnifleet_core.planning import parse_movingai_map, plan_violations

GRID = parse_movingai_map('type octile\nheight 2\nwidth 4\nmap\n....\n.@..\n')


def one(problems, text):
    assert len(problems) >= 1 and any(text in p for p in problems), problems


def test_valid_plan_passes():
    paths = [[(0, 0), (1, 0), (2, 0)], [(3, 1), (3, 0)]]
    assert plan_violations(GRID, [(0, 0), (3, 1)], [(2, 0), (3, 0)], paths) == []


def test_vertex_conflict():
    paths = [[(0, 0), (1, 0)], [(2, 0), (1, 0)]]
    one(plan_violations(GRID, [(0, 0), (2, 0)], [(1, 0), (1, 0)], paths), 'vertex conflict')


def test_parked_robot_is_an_obstacle():
    paths = [[(1, 0)], [(0, 0), (1, 0), (2, 0)]]   # robot 1 passes through robot 0 parked at its goal
    one(plan_violations(GRID, [(1, 0), (0, 0)], [(1, 0), (2, 0)], paths), 'vertex conflict: robots 0 and 1 both at (1, 0) at t=1')


def test_swap_conflict():
    paths = [[(0, 0), (1, 0)], [(1, 0), (0, 0)]]
    one(plan_violations(GRID, [(0, 0), (1, 0)], [(1, 0), (0, 0)], paths), 'swap conflict')


def test_jump_obstacle_outside_and_endpoints():
    one(plan_violations(GRID, [(0, 0)], [(2, 0)], [[(0, 0), (2, 0)]]), 'not a 4-connected move')
    one(plan_violations(GRID, [(0, 0)], [(1, 1)], [[(0, 0), (0, 1), (1, 1)]]), 'is an obstacle')
    one(plan_violations(GRID, [(3, 0)], [(4, 0)], [[(3, 0), (4, 0)]]), 'outside')
    one(plan_violations(GRID, [(0, 0)], [(2, 0)], [[(0, 1), (0, 0)]]), 'its start is (0, 0)')
    one(plan_violations(GRID, [(0, 0)], [(2, 0)], [[(0, 0), (1, 0)]]), 'its goal is (2, 0)')
    one(plan_violations(GRID, [(0, 0)], [(2, 0)], [[]]), 'empty path')
    one(plan_violations(GRID, [(0, 0)], [(2, 0)], []), 'counts differ')
