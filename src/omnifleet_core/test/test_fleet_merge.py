"""Goals at any time (fleet/merge.py): goals merged into one running execution at random times,
executed cell by cell under random delays; the executed schedule is checked by the independent
validator (planning/validate.py): no two robots in one cell, no swaps, only 4-connected moves; it
finishes (no deadlock) and every robot ends at the goal of the last goal it was given."""
from __future__ import annotations

import random

import pytest

from omnifleet_core.fleet import (DependencyGraph, ExecutionParams, FleetExecution, MissionError,
                                  default_scenario, grid_planner)
from omnifleet_core.fleet.merge import MergeError, merge_plan
from omnifleet_core.geometry import Pose2D
from omnifleet_core.planning import parse_movingai_map
from omnifleet_core.planning.validate import plan_violations

OPEN = parse_movingai_map('type octile\nheight 3\nwidth 7\nmap\n.......\n.......\n.......\n',
                          cell_size_m=0.5)
CORRIDOR = parse_movingai_map('type octile\nheight 3\nwidth 7\nmap\n@@@.@@@\n.......\n@@@@@@@\n',
                              cell_size_m=0.5)


def pose(grid, cell, theta=0.0):
    x, y = grid.cell_to_world(cell)
    return Pose2D(x, y, theta)


class CellFleet:
    """Robots that jump one cell per tick along their navigate goals' waypoints, each tick with
    its own probability (random delays and stalls); idle robots stand still. Records every robot's
    cell at every tick."""

    def __init__(self, grid, cells: dict, rng: random.Random):
        self.grid = grid
        self.cell = dict(cells)                  # name -> cell
        self.goal = {}                           # name -> [seq, [cells], k]
        self.rng = rng
        self.speed = {n: rng.uniform(0.2, 1.0) for n in cells}
        self.history = {n: [c] for n, c in cells.items()}
        self.execution: FleetExecution | None = None
        self.tick_count = 0

    def poses(self, names):
        return [pose(self.grid, self.cell[n]) for n in names]

    def tick(self):
        ex = self.execution
        self.tick_count += 1
        if ex is not None and not ex.finished:
            for cmd in ex.step(float(self.tick_count)):
                name = ex.agents[cmd.agent].name
                cells = [self.grid.world_to_cell(x, y) for x, y, _ in cmd.waypoints]
                self.goal[name] = [cmd.seq, cells, 0]
                ex.on_goal_answer(cmd.agent, cmd.seq, True)
        for name in list(self.goal):
            g = self.goal[name]
            if g is None:
                continue
            if self.rng.random() > self.speed[name]:
                continue                                # delayed this tick
            seq, cells, k = g
            self.cell[name] = cells[k]
            if k + 1 == len(cells):
                self.goal[name] = None
                i = ex.index(name)
                ex.on_pose(i, pose(self.grid, self.cell[name]))
                ex.on_goal_result(i, seq, True)
            else:
                g[2] = k + 1
        if self.rng.random() < 0.05:                    # someone stalls for a while
            n = self.rng.choice(list(self.speed))
            self.speed[n] = self.rng.choice([0.05, self.rng.uniform(0.2, 1.0)])
        for n in self.cell:
            self.history[n].append(self.cell[n])
            if ex is not None and ex.index(n) is not None:
                ex.on_pose(ex.index(n), pose(self.grid, self.cell[n]))


def _random_goal(rng, free, taken):
    while True:
        c = rng.choice(free)
        if c not in taken:
            return c


def run_random_merges(seed: int, robots: int = 8, goals: int = 10, cancels=True):
    rng = random.Random(seed)
    scen = default_scenario(robots)
    grid = scen.grid
    names = list(scen.robots)
    free = [(c, r) for r in range(grid.height) for c in range(grid.width) if grid.is_free((c, r))]
    cells = dict(zip(names, rng.sample(free, robots)))
    fleet = CellFleet(grid, cells, rng)
    # The robots run 1-20 times slower than the plan (random delays and stalls): the goals' time
    # limit is out of the way (what is checked here is the merges).
    params = ExecutionParams(step_duration_s=1.0, follow_plan_timing=True,
                             mission_time_margin_s=1e6)
    final_goal = {}                 # name -> goal cell of the last goal accepted for it
    accepted = rejected = preempted = 0
    tag_robots = {}
    t_next = 0
    sent = 0
    while fleet.tick_count < 4000:
        ex = fleet.execution
        if sent < goals and fleet.tick_count >= t_next:
            sent += 1
            t_next = fleet.tick_count + rng.randint(1, 12)
            running = [t for t in tag_robots if ex is not None and not ex.finished
                       and not ex.tag_done(t, float(fleet.tick_count))]
            if cancels and running and rng.random() < 0.2:
                tag = rng.choice(running)
                for cmd in ex.cancel_tag(tag, float(fleet.tick_count)):   # the last goal: park
                    name = ex.agents[cmd.agent].name
                    fleet.cell[name] = grid.world_to_cell(*cmd.waypoints[0][:2])
                    fleet.goal[name] = None
                for n in tag_robots.pop(tag):
                    final_goal.pop(n, None)
                continue
            who = rng.sample(names, rng.randint(1, 3))
            taken = set(fleet.cell.values()) | set(final_goal.values())
            cells_to = []
            for _ in who:
                c = _random_goal(rng, free, taken)
                taken.add(c)
                cells_to.append(c)
            tag = f'goal{sent:02d}'
            gposes = [pose(grid, c) for c in cells_to]
            others = [fleet.cell[n] for n in names
                      if n not in who and (ex is None or ex.finished or ex.index(n) is None)]
            if ex is None or ex.finished:
                ex = FleetExecution(grid, who, gposes, fleet.poses(who), grid_planner(grid, 'auto', 2.0),
                                    params, static_blocked=others, tag=tag)
                ok = ex.plan(float(fleet.tick_count)) == ''
                fleet.execution = ex
                fleet.goal = {n: None for n in names}
            else:
                before = {n: ex.agents[i].tag for n in who if (i := ex.index(n)) is not None}
                why = ex.merge(who, gposes, fleet.poses(who), float(fleet.tick_count), tag, 2.0,
                               static_blocked=others)
                ok = why == ''
                if ok:
                    preempted += sum(1 for n, t in before.items() if not ex.tag_done(t, 0.0))
            if ok:
                accepted += 1
                for n in who:
                    for robots_of in tag_robots.values():
                        if n in robots_of:
                            robots_of.remove(n)
                tag_robots[tag] = who
                for n, c in zip(who, cells_to):
                    final_goal[n] = c
            else:
                rejected += 1
        if sent >= goals and ex is not None and ex.finished:
            break
        fleet.tick()
    ex = fleet.execution
    return fleet, ex, final_goal, accepted, preempted


@pytest.mark.parametrize('seed', range(12))
def test_goals_merged_at_random_times_execute_without_conflict_and_finish(seed):
    fleet, ex, final_goal, accepted, _preempted = run_random_merges(seed)
    assert accepted >= 6
    assert ex.finished, f'not finished after {fleet.tick_count} ticks (a deadlock?)'
    names = list(fleet.history)
    paths = [fleet.history[n] for n in names]
    problems = plan_violations(fleet.grid, [p[0] for p in paths], [p[-1] for p in paths], paths)
    assert problems == []
    for n, c in final_goal.items():
        assert fleet.cell[n] == c, f'{n} ended at {fleet.cell[n]}, its last goal is {c}'


def test_a_new_robot_is_planned_around_a_moving_one_which_keeps_its_path():
    """robot1 runs the corridor; robot2, idle in the pocket, is sent out while robot1 passes: it
    waits for robot1 (its dependency), robot1's path is unchanged."""
    paths = [[(0, 1), (1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (6, 1)]]
    m = merge_plan(CORRIDOR, paths, completed=[1], released=[2], regoal={}, new=[((3, 0), (1, 1))],
                   now_step=1)
    assert m.shift == 1 and m.dropped == [1]
    assert m.paths[0] == paths[0][1:]
    robot2 = m.paths[1]
    assert robot2[0] == (3, 0) and robot2[-1] == (1, 1)
    # It enters the corridor only after robot1 has left (3, 1) by more than one step.
    t_in = robot2.index((3, 1))
    assert t_in >= m.paths[0].index((3, 1)) + 2


def test_no_released_action_waits_for_a_new_robot():
    """robot1, behind its schedule, is released into (1, 1) and (2, 1) (it may be driving there
    now); robot2's shortest way crosses (2, 1) before robot1 gets there in the plan: it must not
    (robot1's released action would then wait for robot2): it crosses further on."""
    paths = [[(0, 1), (0, 1), (0, 1), (0, 1), (1, 1), (2, 1), (3, 1), (4, 1)]]
    m = merge_plan(OPEN, paths, completed=[0], released=[2], regoal={}, new=[((2, 0), (2, 2))],
                   now_step=0)
    robot2 = m.paths[1]
    assert robot2[-1] == (2, 2)
    assert all(c not in ((1, 1), (2, 1)) for c in robot2[:7])
    graph = DependencyGraph.from_paths(m.paths)
    for k in range(2):
        assert all(other == 0 for other, _ in graph.depends_on[0][k])


def test_a_moving_robot_is_preempted_from_its_released_cells():
    paths = [[(0, 1), (1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (6, 1)]]
    m = merge_plan(CORRIDOR, paths, completed=[1], released=[3], regoal={0: (3, 0)}, new=[],
                   now_step=1)
    p = m.paths[0]
    assert p[:2] == [(1, 1), (2, 1)]          # the action it may be in the middle of, kept
    assert p[-1] == (3, 0) and (4, 1) not in p
    assert m.released[0] == 1


def test_a_preempted_robot_released_to_its_goal_turns_at_the_next_cell():
    """robot3, released along the whole top aisle, is given a goal down a cross aisle after one
    cell: its next navigate goal (sent at once) goes from the next cell to the new goal, not on
    to the old one."""
    scen = default_scenario(3)
    g = scen.grid
    ex = FleetExecution(g, ['robot3'], [pose(g, (10, 0))], [pose(g, (2, 0))],
                        grid_planner(g, 'auto', 1.0), ExecutionParams(step_duration_s=2.5), tag='A')
    assert ex.plan(0.0) == ''
    (cmd,) = ex.step(0.0)
    assert cmd.through == 8
    ex.on_goal_answer(0, cmd.seq, True)
    ex.on_pose(0, pose(g, (3, 0)))
    assert ex.merge(['robot3'], [pose(g, (5, 2))], [pose(g, (3, 0))], 3.0, 'B') == ''
    (cmd,) = ex.step(3.1)
    cells = [g.world_to_cell(x, y) for x, y, _ in cmd.waypoints]
    assert cells == [(4, 0), (5, 0), (5, 1), (5, 2)] and cmd.final
    assert ex.outcomes('A')[0].error_msg == 'robot3 preempted by a newer fleet goal (fleet goal B)'


def test_a_goal_that_cannot_be_merged_is_refused_with_the_robot():
    paths = [[(2, 1), (3, 1)]]          # robot1 is released into (3, 1) and parks: the pocket is shut
    with pytest.raises(MergeError, match='robot2: no path'):
        merge_plan(CORRIDOR, paths, completed=[0], released=[1], regoal={}, new=[((3, 0), (6, 1))],
                   now_step=0, names=['robot1', 'robot2'])


def test_preempted_robot_is_reported_on_the_older_goal_and_the_others_carry_on():
    grid = OPEN
    ex = FleetExecution(grid, ['robot1', 'robot2'], [pose(grid, (6, 1)), pose(grid, (0, 0))],
                        [pose(grid, (0, 1)), pose(grid, (6, 0))], grid_planner(grid, 'auto', 1.0),
                        ExecutionParams(step_duration_s=1.0), tag='old')
    assert ex.plan(0.0) == ''
    assert ex.merge(['robot1'], [pose(grid, (3, 2))], [pose(grid, (0, 1))], 0.0, 'new') == ''
    outs = {o.name: o for o in ex.outcomes('old')}
    assert outs['robot1'].error_code == MissionError.CANCELED
    assert outs['robot1'].error_msg == 'robot1 preempted by a newer fleet goal (fleet goal new)'
    assert [a.name for a in ex.agents if a.tag == 'old'] == ['robot2']
    assert not ex.tag_done('old', 0.0)


# Robot A drove along row 0 (its plan passes (3, 0) at step 3); robot B, behind its schedule, has
# not made its first move yet, so the plan keeps its history from step 0. At step 10 an idle robot
# standing in (3, 0) joins the plan.
ROW_A = [(c, 0) for c in range(7)]
LATE_B = [(0, 2), (1, 2), (2, 2)]


def test_a_new_robot_may_stand_where_a_robot_of_the_plan_passed_before_it_joined():
    merged = merge_plan(OPEN, [ROW_A, LATE_B], completed=[6, 0], released=[6, 1], regoal={},
                        new=[((3, 0), (3, 1))], now_step=10)
    assert merged.shift == 0 and merged.paths[2][-1] == (3, 1)


def test_a_new_robot_standing_where_a_late_robot_has_yet_to_pass_is_refused_for_now():
    # A has made only two of its moves: it is still to enter (3, 0), planned at step 3 (before now).
    with pytest.raises(MergeError, match=r'agent 2: another robot is planned in its cell \(3, 0\) '
                                         r'\(agent 0, behind its schedule, has yet to pass it\)'):
        merge_plan(OPEN, [ROW_A, LATE_B], completed=[2, 0], released=[2, 1], regoal={},
                   new=[((3, 0), (3, 1))], now_step=10)
