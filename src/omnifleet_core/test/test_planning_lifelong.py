"""Lifelong MAPF: the step planner, the fixed/free allocators, and the independent run validator
(every run here is checked by it; the negative controls show it catches each kind of violation)."""
import copy
import random

import pytest

from omnifleet_core.planning import parse_movingai_map
from omnifleet_core.planning.allocation import FixedAllocator, FreeAllocator
from omnifleet_core.planning.lifelong import (LifelongInputError, LifelongPlanner, load_agents, load_tasks,
                                              run_lifelong)
from omnifleet_core.planning.lifelong_check import check_lifelong, lifelong_violations

# a small warehouse: shelf blocks between one-cell aisles, a wider hall at the bottom
WAREHOUSE = """type octile
height 9
width 21
map
.....................
.@@@.@@@.@@@.@@@.@@@.
.....................
.@@@.@@@.@@@.@@@.@@@.
.....................
.@@@.@@@.@@@.@@@.@@@.
.....................
.....................
.....................
"""


def instance(n_agents: int, n_tasks: int, seed: int = 1):
    grid = parse_movingai_map(WAREHOUSE)
    free = [(c, r) for r in range(grid.height) for c in range(grid.width) if not grid.blocked[r, c]]
    rng = random.Random(seed)
    starts = rng.sample(free, n_agents)
    errands = [c for c in free if c[1] in (0, 2, 4, 6)]  # errand cells along the shelves
    tasks = [rng.choice(errands) for _ in range(n_tasks)]
    return grid, starts, tasks


def run_checked(grid, starts, tasks, steps, rule, reveal=None, **kw):
    result = run_lifelong(grid, starts, tasks, steps, rule, reveal=reveal, **kw)
    doc = result.to_json_dict()
    check_lifelong(grid.blocked, starts, tasks, doc, rule, result.reveal)
    return result, doc


@pytest.mark.parametrize('rule', ['fixed', 'free'])
def test_runs_are_valid_and_no_agent_is_stuck(rule):
    grid, starts, tasks = instance(25, 5000)
    result, doc = run_checked(grid, starts, tasks, 250, rule)
    assert doc['timeouts'] == 0 and len(doc['paths'][0]) == 251
    assert set(doc['planning_time_s']) == {'p50', 'p99', 'max'}
    assert result.tasks_completed > 100 and result.tasks_completed < len(tasks)
    # deadlock/livelock-free in practice: every task handed out before the last 100 steps was done
    late = [a for a in result.assignments if a.completed_step is None and a.assigned_step < 150]
    assert late == []


def test_free_beats_fixed_by_ten_percent():
    grid, starts, tasks = instance(25, 5000)
    fixed, _ = run_checked(grid, starts, tasks, 200, 'fixed')
    free, _ = run_checked(grid, starts, tasks, 200, 'free')
    assert free.tasks_completed < len(tasks)  # not capped by the task list
    assert free.throughput >= 1.1 * fixed.throughput


def test_head_on_in_an_aisle_resolves():
    grid = parse_movingai_map(WAREHOUSE)
    # two agents meet head-on in the middle aisle, each wanting the other's side
    starts, tasks = [(2, 2), (18, 2)], [(19, 2), (1, 2), (1, 2), (19, 2)]
    result, _doc = run_checked(grid, starts, tasks, 60, 'fixed')
    assert result.tasks_completed == 4


def test_missed_step_time_limit_makes_everyone_wait():
    grid, starts, tasks = instance(5, 50)
    result, doc = run_checked(grid, starts, tasks, 20, 'fixed', step_time_limit_s=1e-9)
    assert result.timeouts == 20
    assert all(p == [p[0]] * 21 for p in doc['paths'])


@pytest.mark.parametrize('core', ['native', 'python'])
def test_planner_step_interface(core):
    grid = parse_movingai_map(WAREHOUSE)
    planner = LifelongPlanner(grid, core=core)
    pos = [(0, 0), (1, 0)]
    moves = planner.step(pos, [(2, 0), None])  # the idle agent makes room
    assert moves == [(1, 0), (2, 0)]
    assert planner.step(pos, [(2, 0), None], deadline=-1.0) is None


@pytest.mark.parametrize('rule', ['fixed', 'free'])
def test_the_compiled_step_matches_the_python_reference(rule):
    # Same rules, different random streams: both runs valid, and neither does more than 10 % worse.
    grid, starts, tasks = instance(25, 5000)
    native, _ = run_checked(grid, starts, tasks, 250, rule, core='native')
    python, _ = run_checked(grid, starts, tasks, 250, rule, core='python')
    assert native.timeouts == python.timeouts == 0
    assert 0.9 <= native.tasks_completed / python.tasks_completed <= 1 / 0.9
    late = [a for a in native.assignments if a.completed_step is None and a.assigned_step < 150]
    assert late == []


def test_the_compiled_step_refuses_bad_cells():
    grid = parse_movingai_map(WAREHOUSE)
    planner = LifelongPlanner(grid, core='native')
    with pytest.raises(ValueError, match='two agents in cell'):
        planner.step([(0, 0), (0, 0)], [None, None])
    with pytest.raises(ValueError, match='goals: cell 22 is not a free cell'):
        planner.step([(0, 0)], [(1, 1)])            # (1, 1) is a shelf
    with pytest.raises(ValueError, match='goals: 1 given for 2 agents'):
        planner.step([(0, 0), (1, 0)], [None])
    with pytest.raises(ValueError, match="core: expected 'native' or 'python'"):
        LifelongPlanner(grid, core='fortran')


def test_fixed_allocator_follows_file_order():
    grid = parse_movingai_map(WAREHOUSE)
    tasks = [(0, 0), (4, 0), (8, 0), (0, 0)]
    alloc = FixedAllocator(grid, tasks, 2)
    assert alloc.update(0, [(0, 2), (0, 0)]) == [(0, 0), (4, 0)]
    assert alloc.update(1, [(0, 0), (1, 0)]) == [(8, 0), (4, 0)]  # agent 0 done: next in file order
    assert [(a.task, a.agent, a.assigned_step, a.completed_step) for a in alloc.assignments] == \
        [(0, 0, 0, 1), (1, 1, 0, None), (2, 0, 1, None)]


def test_free_allocator_reserves_and_reassigns():
    grid = parse_movingai_map('type octile\nheight 1\nwidth 30\nmap\n' + '.' * 30 + '\n')
    c = [(x, 0) for x in range(30)]
    tasks = [c[5], c[28], c[6], c[7]]
    alloc = FreeAllocator(grid, tasks, 2, reveal=2)
    assert alloc.update(0, [c[0], c[29]]) == [c[5], c[28]]
    # agent 1 frees up at 28; agent 0 will be free at 5: task 2 (cell 6) is reserved for agent 0
    assert alloc.update(1, [c[1], c[28]]) == [c[5], c[7]]
    assert alloc.reserved == {0: 2}
    # agent 1 frees up at 7 while agent 0 is still 4 cells from its goal: the reserved task goes to agent 1
    assert alloc.update(22, [c[1], c[7]]) == [c[5], c[6]]
    assert alloc.reserved == {}
    assert [(a.task, a.agent) for a in alloc.assignments] == [(0, 0), (1, 1), (3, 1), (2, 1)]


# ----- files ---------------------------------------------------------------------------------------
def test_files_and_their_errors(tmp_path):
    grid = parse_movingai_map(WAREHOUSE)
    f = tmp_path / 'a.agents'
    for text, needle in (('2\n0\n', 'says 2 agents, the file has 1'), ('1\nx\n', 'expected one integer'),
                         ('1\n189\n', 'off the 21 x 9 map'), ('1\n22\n', 'is blocked'), ('', 'empty')):
        f.write_text(text)
        with pytest.raises(LifelongInputError, match=needle):
            load_agents(f, grid)
    f.write_text('2\n0\n21\n')
    assert load_agents(f, grid) == [(0, 0), (0, 1)]
    t = tmp_path / 't.tasks'
    t.write_text('1\n20\n')
    assert load_tasks(t, grid) == [(20, 0)]
    with pytest.raises(LifelongInputError, match='start on the same cell'):
        run_lifelong(grid, [(0, 0), (0, 0)], [(20, 0)], 5)


# ----- the validator's negative controls -------------------------------------------------------------
@pytest.fixture(scope='module')
def valid_runs():
    grid, starts, tasks = instance(8, 400, seed=3)
    runs = {}
    for rule in ('fixed', 'free'):
        result = run_lifelong(grid, starts, tasks, 80, rule, reveal=6)
        runs[rule] = result.to_json_dict()
    return grid, starts, tasks, runs


def _first_move(doc):
    for i, p in enumerate(doc['paths']):
        for t in range(1, len(p)):
            if p[t] != p[t - 1]:
                return i, t
    raise AssertionError('no move')


def _completed(doc, k=0):
    return [a for a in doc['assignments'] if a['completed_step'] is not None][k]


def corrupt_vertex(grid, doc):
    a, b = doc['paths'][0], doc['paths'][1]
    b[5] = list(a[5])


def corrupt_swap(grid, doc):
    i, t = _first_move(doc)
    j = 1 - i if len(doc['paths']) == 2 else (i + 1) % len(doc['paths'])
    a0, a1 = doc['paths'][i][t - 1], doc['paths'][i][t]
    # agent j made to stand at a1 at t-1 and a0 at t: a swap with agent i
    doc['paths'][j] = [list(a1)] * t + [list(a0)] * (len(doc['paths'][j]) - t)


def corrupt_jump(grid, doc):
    p = doc['paths'][2]
    p[10] = [p[10][0] + 2, p[10][1]] if p[10][0] + 2 < grid.width else [p[10][0] - 2, p[10][1]]


def corrupt_blocked(grid, doc):
    doc['paths'][3][7] = [1, 1]


def corrupt_off_map(grid, doc):
    doc['paths'][3][7] = [grid.width, 0]


def corrupt_start(grid, doc):
    doc['paths'][4] = [list(doc['paths'][5][0])] + doc['paths'][4][1:]


def corrupt_not_at_task(grid, doc):
    a = next(a for a in doc['assignments']
             if a['completed_step'] is not None and a['completed_step'] > a['assigned_step'])
    a['completed_step'] -= 1  # a step before the agent first reached the task


def corrupt_stood_earlier(grid, doc):
    a = _completed(doc)
    a['completed_step'] = min(a['completed_step'] + 3, doc['steps'])
    doc['paths'][a['agent']][a['completed_step']] = doc['paths'][a['agent']][a['completed_step'] - 3]


def corrupt_not_completed(grid, doc):
    _completed(doc)['completed_step'] = None
    doc['tasks_completed'] -= 1
    doc['throughput'] = doc['tasks_completed'] / doc['steps']


def corrupt_count(grid, doc):
    doc['tasks_completed'] += 1


def corrupt_two_at_once(grid, doc):
    mine = [a for a in doc['assignments'] if a['agent'] == 0]
    mine[1]['assigned_step'] = mine[0]['assigned_step']


def corrupt_duplicate_task(grid, doc):
    doc['assignments'].append(dict(doc['assignments'][-1], agent=(doc['assignments'][-1]['agent'] + 1) % 8,
                                   completed_step=None))


def corrupt_rule(grid, doc):
    later = [a for a in doc['assignments'] if a['assigned_step'] > 0]
    later[0]['task'], later[1]['task'] = later[1]['task'], later[0]['task']


def corrupt_window(grid, doc):
    last = max(a['task'] for a in doc['assignments'])
    doc['assignments'][-1]['task'] = last + 50
    doc['assignments'][-1]['completed_step'] = None


CORRUPTIONS = [
    ('vertex', corrupt_vertex, 'vertex conflict'),
    ('swap', corrupt_swap, 'swap conflict'),
    ('jump', corrupt_jump, 'not a wait or a 4-connected move'),
    ('blocked', corrupt_blocked, 'is blocked'),
    ('off map', corrupt_off_map, 'off the'),
    ('start', corrupt_start, 'its start is'),
    ('not at task', corrupt_not_at_task, 'at completed_step'),
    ('stood earlier', corrupt_stood_earlier, 'before completed_step'),
    ('visited not completed', corrupt_not_completed, 'but it is not completed'),
    ('count', corrupt_count, 'tasks_completed'),
    ('two at once', corrupt_two_at_once, 'while it held'),
    ('duplicate', corrupt_duplicate_task, 'committed more than once'),
]


@pytest.mark.parametrize('rule', ['fixed', 'free'])
@pytest.mark.parametrize('name,corrupt,needle', CORRUPTIONS, ids=[c[0] for c in CORRUPTIONS])
def test_validator_catches(valid_runs, rule, name, corrupt, needle):
    grid, starts, tasks, runs = valid_runs
    reveal = 6
    assert lifelong_violations(grid.blocked, starts, tasks, runs[rule], rule, reveal) == []
    doc = copy.deepcopy(runs[rule])
    corrupt(grid, doc)
    found = lifelong_violations(grid.blocked, starts, tasks, doc, rule, reveal, limit=10_000)
    assert any(needle in v for v in found), found


@pytest.mark.parametrize('rule,corrupt,needle', [
    ('fixed', corrupt_rule, 'fixed: the'),
    ('free', corrupt_window, 'not among the 6 visible tasks'),
])
def test_validator_catches_rule_breaks(valid_runs, rule, corrupt, needle):
    grid, starts, tasks, runs = valid_runs
    doc = copy.deepcopy(runs[rule])
    corrupt(grid, doc)
    found = lifelong_violations(grid.blocked, starts, tasks, doc, rule, 6, limit=10_000)
    assert any(needle in v for v in found), found
