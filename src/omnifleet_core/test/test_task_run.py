"""A task's steps and what the end of each does next (omnifleet_core.fleet.task_run)."""
from __future__ import annotations

from omnifleet_core.fleet.task_run import (RETRY_S, STRANDED_FIRST_S, STRANDED_MAX_S,
                                           TRANSIENT_BACKOFF_S, Next, StrandedPairs, TaskRun,
                                           step_ended)

PAIR_STEPS = [('move', {'robot1': (1.25, 1.25, 0.0), 'robot2': (2.25, 1.25, 0.0)}),
              ('dock', ('robot1', 'robot2')), ('carry', (4.25, 1.25, 0.0)), ('undock', None)]
MAX_REJECTIONS = 3
BLOCKED = 'planning failed: no path to its goal (3, 1) around the robots already moving'


def end(run: TaskRun, kind: str, ok: bool, why: str = '', now: float = 10.0, lost: str = '',
        coupled: str = ''):
    return step_ended(run, kind, ok, why, now, MAX_REJECTIONS, lost, coupled)


def docked_run() -> TaskRun:
    """A pair task that has staged and docked, now carrying."""
    run = TaskRun(list(PAIR_STEPS))
    assert end(run, 'move', True).next is Next.ADVANCED
    assert end(run, 'dock', True, coupled='robot1_robot2').next is Next.ADVANCED
    assert run.pair == 'robot1_robot2' and run.steps[run.index][0] == 'carry'
    return run


def test_a_pair_task_runs_its_steps_in_order():
    run = docked_run()
    assert end(run, 'carry', True).next is Next.ADVANCED
    assert end(run, 'undock', True).next is Next.ADVANCED
    assert run.index == len(run.steps) and run.pair == ''


def test_a_failed_undock_at_the_drop_off_delivers_the_task_and_says_the_pair_stays_docked():
    run = docked_run()
    end(run, 'carry', True)
    decision = end(run, 'undock', False, 'the latch did not open')
    assert decision.next is Next.DELIVERED
    assert decision.reason == ('delivered; its undock failed: the latch did not open (the pair '
                               'robot1_robot2 stays docked)')


def test_a_failed_carry_undocks_the_pair_then_re_queues_the_task():
    run = docked_run()
    decision = end(run, 'carry', False, 'navigate goal failed: not arrived', now=20.0)
    assert decision.next is Next.WAIT and run.steps == [('undock', None)] and run.index == 0
    assert run.retry_at == 20.0 and 'undocking robot1_robot2' in decision.reason
    decision = end(run, 'undock', True)
    assert decision.next is Next.REQUEUE
    assert decision.reason == ('its carry failed: navigate goal failed: not arrived (the pair was '
                               'undocked)')


def test_when_that_undock_fails_too_the_task_is_re_queued_with_both_reasons():
    run = docked_run()
    end(run, 'carry', False, 'not arrived')
    decision = end(run, 'undock', False, 'the latch did not open')
    assert decision.next is Next.REQUEUE
    assert decision.reason == 'its carry failed: not arrived; its undock failed: the latch did not open'


def test_a_blocked_way_is_tried_again_with_a_growing_back_off_then_re_queued():
    run = TaskRun([('move', {'robot1': (1.25, 0.25, 0.0)}), ('move', {'robot1': (3.25, 0.25, 0.0)})])
    first = end(run, 'move', False, BLOCKED, now=5.0)
    assert first.next is Next.WAIT and run.retry_at == 5.0 + TRANSIENT_BACKOFF_S
    second = end(run, 'move', False, BLOCKED, now=8.0)
    assert second.next is Next.WAIT and run.retry_at == 8.0 + 2 * TRANSIENT_BACKOFF_S
    third = end(run, 'move', False, BLOCKED, now=13.0)
    assert third.next is Next.REQUEUE and third.reason == f'its move failed: {BLOCKED}'


def test_a_lost_robot_is_never_retried_and_is_named():
    run = docked_run()
    decision = end(run, 'carry', False, BLOCKED, lost='robot2')
    assert decision.next is Next.REQUEUE and decision.lost == 'robot2'
    assert run.steps[run.index][0] == 'carry'          # no undock sent to a robot that is gone


def test_a_canceled_pair_task_undocks_first_then_ends_canceled():
    run = docked_run()
    run.canceling = True
    decision = end(run, 'carry', False, 'canceled', now=30.0)
    assert decision.next is Next.WAIT and run.finish_canceled and not run.canceling
    assert run.steps == [('undock', None)] and run.retry_at == 30.0
    decision = end(run, 'undock', True)
    assert decision.next is Next.CANCELED
    assert decision.reason == 'canceled by its client (the pair undocked)'


def test_a_canceled_single_robot_task_ends_canceled_at_once():
    run = TaskRun([('move', {'robot1': (1.25, 0.25, 0.0)})])
    run.canceling = True
    decision = end(run, 'move', False, 'canceled')
    assert decision.next is Next.CANCELED
    assert decision.reason == 'canceled by its client (during its move: the robots stopped)'


def test_a_clear_step_that_failed_waits_and_one_that_succeeded_sends_the_step():
    run = docked_run()
    decision = end(run, 'clear', False, 'status 6', now=3.0)
    assert decision.next is Next.WAIT and run.retry_at == 3.0 + RETRY_S
    assert run.steps[run.index][0] == 'carry'
    assert end(run, 'clear', True).next is Next.DRIVE and run.steps[run.index][0] == 'carry'
    assert run.clear_failures == 0


def test_failed_clear_steps_back_off_and_are_counted_until_the_step_advances():
    run = docked_run()
    for k in range(1, 4):
        end(run, 'clear', False, 'no path', now=10.0)
        assert run.clear_failures == k and run.retry_at == 10.0 + RETRY_S * k
    end(run, 'carry', True)
    assert run.clear_failures == 0 and run.steps[run.index][0] == 'undock'


def test_a_docked_pairs_carry_whose_start_another_robot_is_planned_through_waits_docked():
    """A robot of the plan planned through a cell the pair covers at its start, now, or a robot
    whose move has started that the merged plan would make wait for the pair: the carry is sent
    again after a back-off with the pair docked (undocking would re-queue a loaded task)."""
    for why in ('planning failed: robot1_robot2: another robot is planned in its cell (5, 10)',
                'planning failed: robot4: its action 5, already released, would wait for '
                'robot1_robot2'):
        run = docked_run()
        decision = end(run, 'carry', False, why, now=20.0)
        assert decision.next is Next.WAIT and run.retry_at == 20.0 + TRANSIENT_BACKOFF_S, why
        assert run.pair == 'robot1_robot2' and run.steps[run.index][0] == 'carry'


def test_a_pair_left_docked_is_undocked_again_with_a_growing_back_off():
    stranded = StrandedPairs()
    stranded.add('robot1_robot2', 'the latch did not open', 100.0)
    coupled = {'robot1_robot2'}
    assert stranded.due(100.0 + STRANDED_FIRST_S - 0.1, coupled) == []
    t = 100.0 + STRANDED_FIRST_S
    assert stranded.due(t, coupled) == ['robot1_robot2']
    assert stranded.due(t + 100, coupled) == []          # in flight: not sent twice
    waits = []
    for _ in range(6):
        line = stranded.ended('robot1_robot2', False, 'the latch did not open', t)
        assert 'still docked' in line and 'the latch did not open' in line
        entry = stranded.pairs['robot1_robot2']
        waits.append(entry.retry_at - t)
        t = entry.retry_at
        assert stranded.due(t, coupled) == ['robot1_robot2']
    assert waits == [10.0, 20.0, 40.0, STRANDED_MAX_S, STRANDED_MAX_S, STRANDED_MAX_S]
    assert stranded.ended('robot1_robot2', True, '', t).startswith('robot1_robot2 undocked at retry 7')
    assert stranded.pairs == {} and stranded.due(t + 1000, coupled) == []


def test_a_stranded_pair_that_is_no_longer_coupled_is_forgotten():
    stranded = StrandedPairs()
    stranded.add('robot1_robot2', 'the latch did not open', 0.0)
    stranded.add('', 'no pair', 0.0)                      # nothing to retry
    assert stranded.due(STRANDED_FIRST_S, set()) == []   # undocked by someone else meanwhile
    assert stranded.pairs == {}
