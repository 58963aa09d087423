"""The dashboard's view of the task queue (omnifleet_ros.dashboard.tasks_view): what the page shows of
/fleet/tasks, the counts, the open tasks first in serving order, and each robot's open task."""
from __future__ import annotations

from omnifleet_interfaces.msg import TaskQueue, TaskState

from omnifleet_ros.dashboard import TASKS_SHOWN, tasks_view


def task(name, state, robots=(), pair=False, age=1.0):
    return TaskState(id=f'{abs(hash(name)):032x}', name=name, state=state, robots=list(robots),
                     needs_pair=pair, age_s=age)


def test_no_dispatcher_heard():
    view, task_of = tasks_view(None)
    assert view['heard'] is False and view['list'] == [] and task_of == {}


def test_counts_order_and_each_robots_open_task():
    msg = TaskQueue(tasks=[task('t3', 'queued'), task('p1', 'to_dropoff', ['robot1', 'robot2'], True),
                           task('t2', 'assigned', ['robot3']), task('t0', 'delivered', ['robot3']),
                           task('t1', 'failed', ['robot4'])],
                    delivered=7, failed=1, canceled=2)
    view, task_of = tasks_view(msg)
    assert (view['open'], view['delivered'], view['failed'], view['canceled']) == (3, 7, 1, 2)
    assert [t['name'] for t in view['list']] == ['t3', 'p1', 't2', 't0', 't1']
    assert view['list'][1]['pair'] and view['list'][1]['robots'] == ['robot1', 'robot2']
    # A robot's open task, never a finished one (robot3 delivered t0 and is reserved for t2; robot4's
    # only task failed).
    assert task_of == {'robot1': 'p1: to_dropoff', 'robot2': 'p1: to_dropoff', 'robot3': 't2: assigned'}


def test_the_list_is_bounded_but_the_counts_are_not():
    msg = TaskQueue(tasks=[task(f't{i}', 'queued') for i in range(TASKS_SHOWN + 25)])
    view, _ = tasks_view(msg)
    assert len(view['list']) == TASKS_SHOWN and view['open'] == TASKS_SHOWN + 25
