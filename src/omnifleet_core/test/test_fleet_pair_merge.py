"""A coupled pair's goal merged into a running plan (fleet/merge.py with ``covers``): the pair is
planned in space-time around the moving robots, and robots merged later around the moving pair.
Executed cell by cell under random delays (test_fleet_merge's CellFleet); the executed history is
checked by footprint_violations (fleet/pairs.py, written apart from the merge): no cell covered by
two agents at one tick, nobody passing through anybody; every agent ends at its last goal."""
from __future__ import annotations

import math
import random

import pytest

from omnifleet_core.fleet import DependencyGraph, ExecutionParams, FleetExecution, grid_planner
from omnifleet_core.fleet.merge import MergeError, merge_plan
from omnifleet_core.fleet.pairs import (FootprintPlanner, PairFootprint, covered,
                                        footprint_violations)
from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.planning import load_map, parse_movingai_map
from omnifleet_core.robot import DEFAULT_ROBOT

from test_fleet_merge import CellFleet, pose

MAP = load_map(DEFAULT_MAP, cell_size_m=0.5)
FITS = MAP.inflated(DEFAULT_ROBOT.footprint_radius_m)
ALONG_X = frozenset({(-1, 0), (0, 0), (1, 0)})     # a lateral pair heading -90 deg (fleet/pairs.py)
PAIR = 'robot1_robot2'


def test_a_pair_waits_in_space_time_for_a_robot_crossing_its_aisle():
    """robot3 runs down cross aisle 10 through row 4; the pair, merged as robot3 starts, carries
    along row 4 across column 10: it is planned around robot3 (it waits or is timed past it), not
    refused, and the merged plan's dependencies keep them apart under any delay."""
    paths = [[(10, 0), (10, 1), (10, 2), (10, 3), (10, 4), (10, 5), (10, 6), (10, 7), (10, 8)]]
    m = merge_plan(FITS, paths, completed=[0], released=[2], regoal={},
                   new=[((6, 4), (14, 4))], now_step=0, names=['robot3', PAIR],
                   covers=[None, ALONG_X], map_grid=MAP)
    pair = m.paths[1]
    assert pair[0] == (6, 4) and pair[-1] == (14, 4)
    assert all(c[1] == 4 for c in pair)
    assert footprint_violations(MAP, m.paths, [None, ALONG_X]) == []
    # The pair covers (10, 4) at some step; it does so only after robot3 has left it.
    t_pair = min(t for t, c in enumerate(pair) if (10, 4) in covered(c, ALONG_X))
    assert t_pair > m.paths[0].index((10, 4))
    graph = DependencyGraph.from_paths(m.paths, [None, ALONG_X])
    assert graph.find_cycle() is None
    first = min(k for k, a in enumerate(graph.actions[1]) if a.goal == (9, 4))  # enters (10, 4)
    assert (0, graph.actions[0].index(
        next(a for a in graph.actions[0] if a.start == (10, 4)))) in graph.depends_on[1][first]


def test_a_robot_is_planned_around_a_moving_pair():
    """The pair carries along row 4; robot3, merged while it moves, must cross row 4: never into a
    cell the pair covers while it covers it (footprints, not the pair's reference cell only)."""
    pair = [(c, 4) for c in range(6, 15)]
    m = merge_plan(FITS, [pair], completed=[0], released=[3], regoal={},
                   new=[((10, 2), (10, 6))], now_step=0, names=[PAIR, 'robot3'],
                   covers=[ALONG_X, None], map_grid=MAP)
    assert m.paths[1][0] == (10, 2) and m.paths[1][-1] == (10, 6)
    assert footprint_violations(MAP, m.paths, [ALONG_X, None]) == []
    assert DependencyGraph.from_paths(m.paths, [ALONG_X, None]).find_cycle() is None


def test_a_pair_that_does_not_fit_at_its_goal_is_refused_with_its_cells():
    with pytest.raises(MergeError, match=r'robot1_robot2 does not fit at its goal cell \(5, 3\)'):
        merge_plan(FITS, [[(0, 0)]], completed=[0], released=[0], regoal={},
                   new=[((6, 4), (5, 3))], now_step=0, names=['robot3', PAIR],
                   covers=[None, ALONG_X], map_grid=MAP)


def test_footprint_violations_sees_overlap_and_passing_through():
    assert footprint_violations(MAP, [[(6, 4)], [(7, 4)]], [ALONG_X, None]) == [
        'agents 0 and 1 both cover (7, 4) at t=0']
    # A two-cell agent steps up a row while robot3 steps down through it.
    open_grid = parse_movingai_map('type octile\nheight 3\nwidth 3\nmap\n...\n...\n...\n')
    passing = footprint_violations(open_grid, [[(1, 0), (1, 1)], [(0, 1), (0, 0)]],
                                   [frozenset({(0, 0), (-1, 0)}), None])
    assert passing == ['agents 0 and 1 pass through each other at t=0->1']
    vertical = frozenset({(0, -1), (0, 0), (0, 1)})
    assert footprint_violations(MAP, [[(5, 2)]], [vertical]) == []
    assert footprint_violations(MAP, [[(6, 2)]], [vertical]) == [
        'agent 0: t=0: it covers cell (6, 1), which is not a free map cell',
        'agent 0: t=0: it covers cell (6, 3), which is not a free map cell']


def _run(seed: int, singles: int = 6, goals: int = 14):
    rng = random.Random(seed)
    names = [PAIR] + [f'robot{k}' for k in range(3, 3 + singles)]
    free = [(c, r) for r in range(MAP.height) for c in range(MAP.width)
            if FITS.is_free((c, r)) and r != 4]
    pair_stops = [(3, 4), (8, 4), (13, 4), (18, 4)]
    cells = {PAIR: pair_stops[0]}
    cells.update(zip(names[1:], rng.sample(free, singles)))
    fleet = CellFleet(FITS, cells, rng)
    fleet.goal = {n: None for n in names}
    params = ExecutionParams(step_duration_s=1.0, follow_plan_timing=True,
                             mission_time_margin_s=1e6)
    planner = FootprintPlanner(FITS, MAP, lambda g: grid_planner(g, 'auto', 2.0),
                               [PairFootprint(PAIR, ALONG_X)])
    final_goal: dict = {}
    merged_pair = merged_while_moving = 0
    sent, t_next = 0, 0
    while fleet.tick_count < 3000:
        ex = fleet.execution
        if sent < goals and fleet.tick_count >= t_next:
            sent += 1
            t_next = fleet.tick_count + rng.randint(2, 10)
            if sent % 3 == 0:
                who = [PAIR]
                here = final_goal.get(PAIR, cells[PAIR])
                targets = [rng.choice([c for c in pair_stops if c != here])]
            else:
                who = rng.sample(names[1:], rng.randint(1, 2))
                taken = set(fleet.cell.values()) | set(final_goal.values())
                taken |= {c for s in pair_stops for c in covered(s, ALONG_X)}
                targets = rng.sample([c for c in free if c not in taken], len(who))
            outside = []
            for n in names:
                if n not in who and (ex is None or ex.finished or ex.index(n) is None):
                    outside += (covered(fleet.cell[n], ALONG_X) if n == PAIR else [fleet.cell[n]])
            gposes = [pose(MAP, c, -math.pi / 2) for c in targets]
            if ex is None or ex.finished:
                ex = FleetExecution(FITS, who, gposes, fleet.poses(who), planner, params,
                                    static_blocked=outside, tag=f'g{sent}')
                ok = ex.plan(float(fleet.tick_count)) == ''
                fleet.execution = ex
            else:
                moving = any(not a.settled for a in ex.agents)
                ok = ex.merge(who, gposes, fleet.poses(who), float(fleet.tick_count), f'g{sent}',
                              2.0, static_blocked=outside) == ''
                if ok and PAIR in who and moving:
                    merged_while_moving += 1
            if ok:
                merged_pair += PAIR in who
                final_goal.update(zip(who, targets))
        if sent >= goals and ex is not None and ex.finished:
            break
        fleet.tick()
    return fleet, final_goal, merged_pair, merged_while_moving


@pytest.mark.parametrize('seed', range(6))
def test_pair_goals_merged_among_moving_robots_execute_without_footprint_conflicts(seed):
    fleet, final_goal, merged_pair, merged_while_moving = _run(seed)
    assert merged_pair >= 2
    ex = fleet.execution
    assert ex.finished, f'not finished after {fleet.tick_count} ticks (a deadlock?)'
    names = list(fleet.history)
    covers = [ALONG_X if n == PAIR else None for n in names]
    assert footprint_violations(MAP, [fleet.history[n] for n in names], covers, limit=3) == []
    for n, c in final_goal.items():
        assert fleet.cell[n] == c, f'{n} ended at {fleet.cell[n]}, its last goal is {c}'


def test_pair_goals_are_merged_while_other_robots_move():
    assert sum(_run(seed)[3] for seed in range(6)) >= 6


def test_latched_members_leave_the_plan_and_their_pair_is_merged_where_they_stood():
    """robot1 and robot2 arrived at a pick-up in the running plan and latched there (robot3 still
    moving): retired, they cover no cell, so the pair's carry from their cells is merged (before,
    their parked cells clash with the pair's own); after
    the undock the pair retires and a new goal for robot1 adds it afresh from its pose."""
    planner = FootprintPlanner(FITS, MAP, lambda g: grid_planner(g, 'auto', 2.0), [])
    ex = FleetExecution(FITS, ['robot1', 'robot2', 'robot3'],
                        [pose(MAP, (8, 4)), pose(MAP, (9, 4)), pose(MAP, (20, 0))],
                        [pose(MAP, (8, 2)), pose(MAP, (9, 6)), pose(MAP, (15, 8))], planner,
                        ExecutionParams(step_duration_s=1.0), tag='fetch')
    assert ex.plan(0.0) == ''
    for i in (0, 1):                                   # both arrive (their poses complete the plan)
        for cell in ex.paths[i][1:]:
            ex.on_pose(i, pose(MAP, cell))
        ex.agents[i].arrived = True
    planner.add(PairFootprint(PAIR, ALONG_X))
    refused = ex.merge([PAIR], [pose(MAP, (14, 4), -math.pi / 2)],
                       [pose(MAP, (8, 4), -math.pi / 2)], 1.0, 'carry')
    assert refused.startswith('robot1_robot2: '), refused
    assert ex.retire('robot1') and ex.retire('robot2')
    assert not ex.retire('robot3')                     # still on its way
    assert ex.index('robot1') is None
    assert ex.merge([PAIR], [pose(MAP, (14, 4), -math.pi / 2)], [pose(MAP, (8, 4), -math.pi / 2)],
                    1.0, 'carry') == ''
    assert ex.paths[ex.index(PAIR)][-1] == (14, 4)
    i = ex.index(PAIR)
    for cell in ex.paths[i][1:]:
        ex.on_pose(i, pose(MAP, cell, -math.pi / 2))
    ex.agents[i].arrived = True
    ex.set_unresponsive(i, 'no pose for 1.2 s', 3.0)     # undocked: the pair's pose stream ended
    assert ex.retire(PAIR)
    assert ex.merge(['robot1'], [pose(MAP, (10, 2))], [pose(MAP, (13, 4))], 2.0, 'next') == ''
    i = ex.index('robot1')
    assert i == len(ex.agents) - 1 and ex.paths[i][0] == (13, 4) and ex.paths[i][-1] == (10, 2)
    covers = ex.covers()
    assert footprint_violations(MAP, ex.paths, covers) == []
