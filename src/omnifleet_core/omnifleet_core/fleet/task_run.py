"""A task's execution, step by step: what the end of each step's goal does next (no ROS).

A task runs as a list of steps, each one goal of the fleet's actions: ``('move', {robot: (x, y,
theta)})`` (a FleetMove), ``('dock', (robot_a, robot_b))``, ``('carry', (x, y, theta))`` (a FleetMove
of the docked pair by its name) and ``('undock', None)``; a ``('clear', {robot: pose})`` step (idle
robots moved off a pair's way) is sent in front of a step without being one of them.
``omnifleet_ros.task_dispatcher`` sends the goals and acts on the :class:`Decision` that
:func:`step_ended` returns when one ends:

- a failure that says the way is blocked for now (:data:`TRANSIENT_FAILURES`) is sent again after a
  back-off, :data:`TRANSIENT_BACKOFF_S` times the failures so far, up to ``max_rejections`` times;
- any other failure re-queues the task; a docked pair is undocked first (left docked, its two robots
  would stay coupled, and the task's next robots blocked by them), then re-queued;
- a failed undock at the drop-off ends the task delivered, saying so: the load is at its drop-off,
  and the pair stays docked (a re-queued task would send other robots to fetch a load that is
  already delivered); the dispatcher keeps such a pair in :class:`StrandedPairs` and tries its
  undock again, with a growing back-off, until it comes apart (its robots are of no use docked);
- a task canceled while its pair is docked is undocked first, then ends canceled.
Times are the caller's monotonic clock [s].
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

# Failures that say the way is blocked now, not that the goal is wrong: a FleetMove that found no
# path around the robots already moving or standing outside the plan (omnifleet_core.fleet.merge and
# execution), whose cell a robot outside the plan holds (a docked pair waiting for its carry) or a
# robot of the plan is planned in now (a pair's footprint at its start), whose merged plan would
# make a robot's move that has already started wait for it (fleet.merge: once that move is done the
# merge can go behind it), a dock or undock that a robot is in the way of (the fleet planner's
# claim). (Re-queued at once, a task used its 3 attempts within 0.4 s in a shift of 8 robots; in a
# 20-robot shift a docked pair's carry refused as 'already released, would wait for' the pair was
# undocked and its task re-queued.)
WALLED_IN = 'around the robots standing outside the plan'   # the dispatcher clears the way of idle robots
TRANSIENT_FAILURES = ('around the robots already moving', WALLED_IN,
                      'is taken by a robot outside the plan', 'another robot is planned in its cell',
                      'already released, would wait for', 'is in the way of')
TRANSIENT_BACKOFF_S = 2.0
RETRY_S = 0.5       # a refused or blocked step is sent again after this long
CLEAR_TRIES = 5     # failed clear moves in a row before the step goes without one (it may then
                    # fail for now and, in the end, re-queue the task: new robots, a new way)


@dataclass
class TaskRun:
    """How far a task got: its steps and the goal in flight."""

    steps: list                      # [(kind, payload)], see the module docstring
    index: int = 0
    handle: object = None            # the goal handle of the running step
    sent: bool = False               # a goal of this step is in flight (sent, not answered)
    token: int = 0                   # the current step's send token (stale answers are ignored)
    rejections: int = 0              # non-busy rejections of the current step in a row
    retry_at: float = 0.0
    pair: str = ''                   # the docked pair's name, once docked
    canceling: bool = False
    evicted: tuple = ()              # robots taken along to make room in the running move
    finish_canceled: bool = False    # canceled: the pair is being undocked, then the task ends
    requeue_reason: str = ''         # a docked pair's step failed: undocking, then re-queued
    transient: int = 0               # transient failures so far (TRANSIENT_FAILURES)
    refused: str = ''                # fingerprint of the last FleetMove refused (reason not judged yet)
    clear_failures: int = 0          # clear moves of the current step failed in a row
    last_reason: str = ''

    def undock_then_cancel(self, now: float) -> None:
        """A canceled pair task: its docked pair is released first, then the task ends canceled."""
        self.steps, self.index = [('undock', None)], 0
        self.canceling, self.finish_canceled, self.retry_at = False, True, now


class Next(enum.Enum):
    WAIT = 'wait'            # nothing now: the step (or the undock put first) is sent at retry_at
    DRIVE = 'drive'          # send the current step now (a clear step made way for it)
    ADVANCED = 'advanced'    # the step succeeded and the run is on its next step (or past its last)
    REQUEUE = 'requeue'
    DELIVERED = 'delivered'
    CANCELED = 'canceled'


@dataclass(frozen=True)
class Decision:
    next: Next
    reason: str = ''         # why (the task's detail or the log line)
    lost: str = ''           # with REQUEUE: the robot the fleet lost, if that is why


def step_ended(run: TaskRun, kind: str, succeeded: bool, why: str, now: float,
               max_rejections: int, lost: str = '', coupled_name: str = '') -> Decision:
    """The step ``kind`` of ``run`` ended (``succeeded``, or failed for ``why``; ``lost``: the robot of
    the task the fleet reports unresponsive, if any; ``coupled_name``: a dock's pair). Updates ``run``
    and says what the dispatcher does next."""
    run.handle, run.evicted = None, ()
    if run.canceling or (run.finish_canceled and not succeeded):
        if run.pair and kind != 'undock':
            run.undock_then_cancel(now)
            return Decision(Next.WAIT, f'canceled: undocking {run.pair} first')
        return Decision(Next.CANCELED, f'canceled by its client (during its {kind}: the robots '
                                       f'stopped)')
    if kind == 'clear':                     # the way is clear (or not yet): the step goes next
        if not succeeded:
            run.clear_failures += 1
            run.last_reason = f'moving robots aside for the pair: {why}'
            run.retry_at = now + RETRY_S * run.clear_failures
            return Decision(Next.WAIT, run.last_reason)
        run.clear_failures = 0
        return Decision(Next.DRIVE)
    if not succeeded:
        return _failed(run, kind, why, now, max_rejections, lost)
    if kind == 'dock':
        run.pair = coupled_name
    elif kind == 'undock':
        run.pair = ''
        if run.requeue_reason:
            return Decision(Next.REQUEUE, run.requeue_reason + ' (the pair was undocked)')
    run.index += 1
    run.clear_failures = 0
    if run.finish_canceled and run.index >= len(run.steps):
        return Decision(Next.CANCELED, 'canceled by its client (the pair undocked)')
    return Decision(Next.ADVANCED)


def _failed(run: TaskRun, kind: str, why: str, now: float, max_rejections: int,
            lost: str) -> Decision:
    if (not lost and any(t in why for t in TRANSIENT_FAILURES)
            and (kind in ('dock', 'undock') or (kind in ('move', 'carry') and not run.requeue_reason))
            and run.transient + 1 < max_rejections):
        run.transient += 1
        run.last_reason = why
        run.retry_at = now + TRANSIENT_BACKOFF_S * run.transient
        return Decision(Next.WAIT, f'its {kind} failed for now ({why}); sent again in '
                                   f'{TRANSIENT_BACKOFF_S * run.transient:.0f} s')
    if run.requeue_reason:                  # the undock after a failed step failed too
        return Decision(Next.REQUEUE, run.requeue_reason + f'; its undock failed: {why}', lost)
    if kind == 'undock':                    # at the drop-off: the load is there
        return Decision(Next.DELIVERED, f'delivered; its undock failed: {why} (the pair '
                                        f'{run.pair} stays docked)')
    if run.pair and not lost:
        run.requeue_reason = f'its {kind} failed: {why}'
        run.steps, run.index, run.retry_at = [('undock', None)], 0, now
        return Decision(Next.WAIT, f'{run.requeue_reason}; undocking {run.pair} before it is '
                                   f're-queued')
    return Decision(Next.REQUEUE, f'its {kind} failed: {why}', lost)


STRANDED_FIRST_S = 5.0      # the first undock retry of a pair left docked, after this long
STRANDED_MAX_S = 60.0       # the back-off between retries doubles up to this


@dataclass
class _Stranded:
    reason: str
    retry_at: float
    members: tuple = ()          # the pair's robots (robot_a, robot_b)
    attempts: int = 0
    in_flight: bool = False


class StrandedPairs:
    """Pairs a task left docked (their undock failed): each is undocked again after a back-off
    (STRANDED_FIRST_S, doubling up to STRANDED_MAX_S) until an undock succeeds or the pair is gone."""

    def __init__(self) -> None:
        self.pairs: dict[str, _Stranded] = {}

    def add(self, pair: str, reason: str, now: float, members=()) -> None:
        if pair and pair not in self.pairs:
            self.pairs[pair] = _Stranded(reason, now + STRANDED_FIRST_S, tuple(members))

    def members(self, pair: str) -> tuple:
        """The robots of ``pair`` as added (empty if unknown)."""
        entry = self.pairs.get(pair)
        return entry.members if entry else ()

    def due(self, now: float, coupled: set[str]) -> list[str]:
        """The pairs to send an undock now (marked in flight); pairs no longer ``coupled`` (the
        names of the latched pairs now) are forgotten."""
        for pair in [p for p in self.pairs if p not in coupled and not self.pairs[p].in_flight]:
            del self.pairs[pair]
        out = []
        for pair, entry in self.pairs.items():
            if not entry.in_flight and now >= entry.retry_at:
                entry.in_flight = True
                out.append(pair)
        return out

    def ended(self, pair: str, succeeded: bool, why: str, now: float) -> str:
        """An undock sent by :meth:`due` ended; returns the line to log."""
        entry = self.pairs.get(pair)
        if entry is None:
            return ''
        if succeeded:
            del self.pairs[pair]
            return f'{pair} undocked at retry {entry.attempts + 1} (left docked: {entry.reason})'
        entry.attempts += 1
        entry.in_flight = False
        wait = min(STRANDED_MAX_S, STRANDED_FIRST_S * 2 ** entry.attempts)
        entry.retry_at = now + wait
        entry.reason = why
        return f'{pair} is still docked: undock retry {entry.attempts} failed ({why}); again in {wait:.0f} s'
