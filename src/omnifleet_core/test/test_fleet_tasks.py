"""The task model, its checks, the queue and the allocators (omnifleet_core.fleet.tasks), on the
default warehouse map (25 x 13 cells of 0.5 m; rows 1, 3, ... are racks with free columns 0, 5, 10,
15, 20, 24)."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.fleet.tasks import (BaselineAllocator, pair_site_cells, RobotView, TaskAllocator, TaskError,
                                        TaskQueue, TaskSpec, TaskState, check_task, partner_cell,
                                        pair_tasks_to_hold, travel_remaining)
from omnifleet_core.planning import Grid, load_map
from omnifleet_core.planning.distance import DistanceCache

FITS = load_map(DEFAULT_MAP).inflated(0.15)
CACHE = DistanceCache(FITS)


def at(col, row, theta=0.0):
    return ((col + 0.5) * 0.5, (row + 0.5) * 0.5, theta)


def spec(pick=(2, 0), drop=(7, 2), **kw) -> TaskSpec:
    return TaskSpec(at(*pick), at(*drop), **kw)


def add(queue, tid, pick=(2, 0), drop=(7, 2), now=0.0, **kw):
    s = spec(pick, drop, **kw)
    reason, p, d = check_task(s, FITS, CACHE)
    assert reason is None, reason
    return queue.add(tid, s, p, d, now)


# ---- checks ----------------------------------------------------------------------------------

@pytest.mark.parametrize('task, field, words', [
    (TaskSpec(at(2, 0), (1e9, 0.25, 0.0)), 'dropoff', 'outside the map'),
    (TaskSpec((-0.1, 0.25, 0.0), at(2, 0)), 'pickup', 'outside the map'),
    (TaskSpec((math.nan, 0.25, 0.0), at(2, 0)), 'pickup.x', 'not a finite number'),
    (TaskSpec(at(2, 0), (0.25, math.inf, 0.0)), 'dropoff.y', 'not a finite number'),
    (TaskSpec(at(2, 0, math.nan), at(3, 0)), 'pickup.theta', 'not a finite number'),
    (TaskSpec(at(2, 0, 100.0), at(3, 0)), 'pickup.theta', 'rad'),
    (TaskSpec(at(2, 1), at(3, 0)), 'pickup', 'obstacle'),
    (TaskSpec(at(3, 0), at(3, 3)), 'dropoff', 'obstacle'),
    (TaskSpec(at(3, 0), (1.6, 0.4, 1.0)), 'dropoff', 'is the pick-up cell'),
    (TaskSpec(at(3, 0), at(4, 0), priority=101), 'priority', '0..100'),
    (TaskSpec(at(3, 0), at(4, 0), priority=-1), 'priority', '0..100'),
    (TaskSpec(at(3, 0), at(4, 0), priority=1.5), 'priority', 'integer'),
    (TaskSpec(at(3, 0), at(4, 0), earliest_start_s=math.nan), 'earliest_start_s', 'finite'),
    (TaskSpec(at(3, 0), at(4, 0), earliest_start_s=-1.0), 'earliest_start_s', ''),
    (TaskSpec(at(3, 0), at(4, 0), name='x' * 65), 'name', '64'),
    (TaskSpec(at(3, 0), at(4, 0), name='a\nb'), 'name', 'printable'),
    # robot_b's cell 2 cells on the left of heading 0 (+y) from (3, 0) is (3, 2): free; from
    # heading pi it is (3, -2): off the map
    (TaskSpec(at(3, 0, math.pi), at(7, 2), needs_pair=True), 'pickup', 'pair task'),
    # from (0, 2) at heading -pi/2 robot_b waits at (2, 2), but the docked pair would cover (-1, 2)
    (TaskSpec(at(0, 2, -math.pi / 2), at(12, 2, -math.pi / 2), needs_pair=True), 'pickup',
     'which the docked pair covers'),
])
def test_a_bad_task_is_rejected_with_the_field_and_the_reason(task, field, words):
    reason, pick, drop = check_task(task, FITS, CACHE)
    assert reason is not None and reason.startswith(field + ':'), reason
    assert words in reason, reason
    assert pick is None and drop is None


def test_an_unreachable_cell_is_rejected():
    walled = Grid.from_occupancy(5, 3, [0, 0, 100, 0, 0] * 3, 0.5)  # a wall down column 2
    cache = DistanceCache(walled)
    reason, _, _ = check_task(TaskSpec(at(0, 0), at(4, 0)), walled, cache)
    assert reason.startswith('dropoff:') and 'cannot be reached' in reason, reason
    reason, _, _ = check_task(TaskSpec(at(3, 0), at(4, 1)), walled, cache, robot_cells=[(0, 0)])
    assert reason.startswith('pickup:') and 'any robot' in reason, reason
    reason, pick, drop = check_task(TaskSpec(at(3, 0), at(4, 1)), walled, cache,
                                    robot_cells=[(0, 0), (4, 2)])
    assert reason is None and pick == (3, 0) and drop == (4, 1)


def test_a_pair_task_whose_second_robot_would_cross_an_obstacle_to_dock_is_rejected():
    # robot_b waits at (3, 0), two cells from the pick-up (1, 0); the cell between is a wall
    grid = Grid.from_occupancy(8, 2, [0, 0, 100, 0, 0, 0, 0, 0] + [0] * 8, 0.5)
    reason, _, _ = check_task(TaskSpec(at(1, 0, -math.pi / 2), at(5, 1, -math.pi / 2),
                                       needs_pair=True), grid, DistanceCache(grid))
    assert reason.startswith('pickup:') and '(2, 0)' in reason and 'crosses to dock' in reason, reason


def test_a_pair_task_s_site_cells_are_its_docking_line_and_the_pair_s_cover():
    sites = pair_site_cells((5, 2), -math.pi / 2, (12, 6), 0.0)
    # pick-up: the cover (4, 2) and (6, 2), robot_b's waiting cell (7, 2); drop-off: the cover
    # along heading 0's long axis (y): (12, 5) and (12, 7)
    assert {(4, 2), (6, 2), (7, 2), (12, 5), (12, 7)} <= sites
    assert (5, 3) not in sites and (13, 6) not in sites


def test_a_good_task_gives_its_cells():
    reason, pick, drop = check_task(spec((2, 0), (5, 3), priority=7, earliest_start_s=3.0,
                                         needs_pair=False, name='order 7'), FITS, CACHE)
    assert reason is None and pick == (2, 0) and drop == (5, 3)


def test_the_partner_cell_is_on_robot_as_left():
    assert partner_cell((3, 0), 0.0) == (3, 2)          # heading +x: left is +y (a larger row)
    assert partner_cell((5, 2), -math.pi / 2) == (7, 2)   # heading -y: left is +x
    assert partner_cell((5, 2), math.pi / 2) == (3, 2)


# ---- the queue --------------------------------------------------------------------------------

def test_a_task_goes_through_its_states_and_records_the_timings():
    q = TaskQueue()
    t = add(q, 'a', now=1.0)
    assert t.state is TaskState.QUEUED
    q.assign('a', ('robot1',), 2.0)
    assert t.state is TaskState.ASSIGNED and t.robots == ('robot1',) and t.committed
    q.start('a', 2.5)
    q.advance('a', TaskState.LOADED, 4.0)
    q.advance('a', TaskState.TO_DROPOFF, 4.1)
    q.advance('a', TaskState.DELIVERED, 9.0)
    assert (t.state, t.assigned_s, t.loaded_s, t.ended_s, t.attempts) == (
        TaskState.DELIVERED, 2.0, 4.0, 9.0, 1)
    assert [h[1] for h in t.history] == ['queued', 'assigned', 'to_pickup', 'loaded', 'to_dropoff',
                                        'delivered']
    assert q.counts[TaskState.DELIVERED] == 1


def test_illegal_changes_are_refused_and_change_nothing():
    q = TaskQueue()
    add(q, 'a')
    with pytest.raises(TaskError):
        q.advance('a', TaskState.LOADED, 1.0)       # not started
    with pytest.raises(TaskError):
        q.start('a', 1.0)                            # not committed
    q.assign('a', ('robot1',), 1.0)
    add(q, 'b')
    with pytest.raises(TaskError, match='robot1 already serves task a'):
        q.assign('b', ('robot1',), 1.0)
    q.cancel('a', 2.0)
    with pytest.raises(TaskError, match='already canceled'):
        q.fail('a', 'late', 3.0)
    with pytest.raises(TaskError):
        q.add('b', spec(), (2, 0), (7, 2), 3.0)     # the same id twice
    assert q.get('b').state is TaskState.QUEUED


def test_serving_order_is_priority_then_acceptance():
    q = TaskQueue()
    for i, p in enumerate([0, 5, 0, 5, 9]):
        add(q, f't{i}', priority=p, now=float(i))
    assert [t.id for t in q.waiting()] == ['t4', 't1', 't3', 't0', 't2']
    assert q.queue_position('t4') == 0 and q.queue_position('t2') == 4


def test_a_lost_robot_s_tasks_are_requeued_never_dropped():
    q = TaskQueue()
    add(q, 'a')
    add(q, 'b', pick=(4, 0))
    add(q, 'c', pick=(6, 0))
    q.assign('a', ('robot1',), 1.0)
    q.start('a', 1.0)
    q.advance('a', TaskState.LOADED, 2.0)
    q.reserve({'b': 'robot1'}, 2.0)
    back = q.robot_lost('robot1', 'its nodes died', 3.0)
    assert sorted(t.id for t in back) == ['a', 'b']
    assert all(q.get(i).state is TaskState.QUEUED and q.get(i).robots == () for i in 'abc')
    assert 'robot1 was lost: its nodes died' in q.get('a').detail
    # Its place in the queue is kept (acceptance order) and it can be served by another robot.
    assert [t.id for t in q.waiting()] == ['a', 'b', 'c']
    q.assign('a', ('robot2',), 4.0)
    assert q.get('a').attempts == 2 and q.get('a').assigned_s == 1.0


def test_finished_tasks_are_counted_and_the_history_is_bounded():
    q = TaskQueue(history=3)
    for i in range(10):
        add(q, f't{i}')
        q.cancel(f't{i}', float(i))
    assert q.counts[TaskState.CANCELED] == 10 and len(q.tasks) == 3
    assert [t.id for t in q.finished()] == ['t7', 't8', 't9']


# ---- allocation --------------------------------------------------------------------------------

def free(name, cell):
    return RobotView(name, cell, True)


def test_the_nearest_free_robot_takes_a_task():
    q = TaskQueue()
    add(q, 'a', pick=(20, 0), drop=(22, 2))
    robots = [free('robot1', (0, 0)), free('robot2', (18, 0))]
    out = TaskAllocator(FITS, CACHE).allocate(q, robots, 0.0)
    assert out.start == {'a': ('robot2',)}
    assert BaselineAllocator().allocate(q, robots, 0.0).start == {'a': ('robot1',)}


def test_a_higher_priority_task_goes_first_whatever_the_distance():
    q = TaskQueue()
    add(q, 'near', pick=(1, 0), drop=(3, 0))
    add(q, 'urgent', pick=(24, 12), drop=(22, 12), priority=50)
    out = TaskAllocator(FITS, CACHE).allocate(q, [free('robot1', (0, 0))], 0.0)
    assert out.start == {'urgent': ('robot1',)}


def test_a_task_waits_for_its_earliest_start():
    q = TaskQueue()
    add(q, 'later', now=0.0, earliest_start_s=5.0)
    alloc = TaskAllocator(FITS, CACHE)
    assert alloc.allocate(q, [free('robot1', (0, 0))], 4.9).start == {}
    assert alloc.allocate(q, [free('robot1', (0, 0))], 5.0).start == {'later': ('robot1',)}


def test_a_busy_robot_that_will_be_free_nearby_gets_a_reservation_and_loses_it_to_a_better_one():
    q = TaskQueue()
    add(q, 'running', pick=(0, 2), drop=(20, 0))
    add(q, 'next', pick=(21, 0), drop=(23, 2))
    q.assign('running', ('robot1',), 0.0)
    q.start('running', 0.0)
    alloc = TaskAllocator(FITS, CACHE)
    # robot1 will be free at (20, 0), next to the pick-up; robot2 is free but far: with fewer free
    # robots than... robot2 is free, so it takes 'next' (a free robot always before a busy one).
    busy = RobotView('robot1', (10, 0), False, (20, 0), travel_remaining(CACHE, FITS, q.get('running'),
                                                                           (10, 0)))
    out = alloc.allocate(q, [busy, free('robot2', (0, 12))], 0.0)
    assert out.start == {'next': ('robot2',)}
    # With another task visible, robot1 is reserved the one near where it will be free.
    add(q, 'far', pick=(0, 10), drop=(2, 12))
    out = alloc.allocate(q, [busy, free('robot2', (0, 12))], 0.0)
    assert out.start == {'far': ('robot2',)} and out.reserve == {'next': 'robot1'}
    q.reserve(out.reserve, 0.0)
    assert q.get('next').state is TaskState.ASSIGNED and q.get('next').robots == ('robot1',)
    # robot3 frees up right beside 'next' before robot1 is done: it takes it, the reservation goes.
    q.assign('far', ('robot2',), 0.1)
    busy2 = RobotView('robot2', (0, 12), False, (2, 12), 6)
    out = alloc.allocate(q, [busy, busy2, free('robot3', (22, 0))], 1.0)
    assert out.start == {'next': ('robot3',)}
    q.reserve(out.reserve, 1.0)
    assert q.get('next').state is TaskState.QUEUED        # until it is committed to robot3
    q.assign('next', ('robot3',), 1.0)
    assert q.get('next').robots == ('robot3',) and q.get('next').committed


def test_a_pair_task_takes_the_two_free_robots_that_meet_soonest():
    q = TaskQueue()
    add(q, 'pair', pick=(12, 2, -math.pi / 2), drop=(12, 6, -math.pi / 2), needs_pair=True)
    # robot_a goes to (12, 2), robot_b to its partner cell (14, 2)
    robots = [free('robot1', (0, 0)), free('robot2', (11, 2)), free('robot3', (15, 2)),
              free('robot4', (24, 12))]
    out = TaskAllocator(FITS, CACHE).allocate(q, robots, 0.0)
    assert out.start == {'pair': ('robot2', 'robot3')}
    assert BaselineAllocator().allocate(q, robots, 0.0).start == {'pair': ('robot1', 'robot2')}


def test_free_robots_wait_for_a_pair_task_at_the_head_of_the_queue():
    q = TaskQueue()
    add(q, 'pair', pick=(12, 2, -math.pi / 2), drop=(12, 6, -math.pi / 2), needs_pair=True)
    add(q, 'single', pick=(1, 0), drop=(3, 0))
    out = TaskAllocator(FITS, CACHE).allocate(q, [free('robot1', (0, 0))], 0.0)
    assert out.start == {} and out.reserve == {}


def test_a_pair_task_whose_way_meets_an_active_pair_task_s_is_held():
    ways = [('late', {(5, 8), (6, 8), (7, 8)}), ('apart', {(5, 2), (6, 2)}),
            ('later', {(4, 8), (5, 8)})]
    started = {'early': {(7, 8), (8, 8)}}
    assert pair_tasks_to_hold(ways, started) == {'late': 'early', 'later': 'late'}
    # none started: the first of two that meet goes first
    assert pair_tasks_to_hold(ways, {}) == {'later': 'late'}


def test_a_held_pair_task_at_the_head_does_not_hold_up_the_tasks_behind_it():
    q = TaskQueue()
    add(q, 'pair', pick=(12, 2, -math.pi / 2), drop=(12, 6, -math.pi / 2), needs_pair=True)
    add(q, 'single', pick=(1, 0), drop=(3, 0))
    robots = [free('robot1', (0, 0)), free('robot2', (11, 2)), free('robot3', (15, 2))]
    out = TaskAllocator(FITS, CACHE).allocate(q, robots, 0.0, held={'pair'})
    assert 'pair' not in out.start and out.start['single'] == ('robot1',)
    base = BaselineAllocator().allocate(q, robots, 0.0, held={'pair'})
    assert base.start == {'single': ('robot1',)}


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 24), st.integers(0, 24)),
                min_size=1, max_size=12),
       st.lists(st.integers(0, 24), min_size=1, max_size=5, unique=True))
def test_allocation_never_gives_a_robot_two_tasks_nor_a_task_two_robots(tasks, robot_cols):
    q = TaskQueue()
    for i, (p, a, b) in enumerate(tasks):
        if a == b:
            continue
        add(q, f't{i}', pick=(a, 0), drop=(b, 2), priority=p)
    robots = [free(f'robot{k}', (c, 4)) for k, c in enumerate(robot_cols)]
    for alloc in (TaskAllocator(FITS, CACHE), BaselineAllocator()):
        out = alloc.allocate(q, robots, 0.0)
        used = [r for rs in out.start.values() for r in rs]
        assert len(used) == len(set(used))
        assert len(out.start) == min(len(robots), len(q.waiting()))
        if isinstance(alloc, TaskAllocator) and q.waiting():
            # priorities: no waiting task left out has a higher priority than one served
            served = [q.get(t).priority for t in out.start]
            left = [t.priority for t in q.waiting() if t.id not in out.start]
            assert not left or not served or max(left) <= min(served)
