"""Transport tasks of the fleet: the task model, its checks, the queue and the allocation (pure
Python, no ROS; the ROS node is omnifleet_ros.task_dispatcher).

A task carries a load from a pick-up cell to a drop-off cell of the fleet's map, with a priority (0 ..
100, higher first), an earliest start (seconds after it was accepted) and whether the load needs a
docked pair. Its states (:class:`TaskState`)::

    queued -> assigned(robot) -> to_pickup -> loaded -> to_dropoff -> delivered
       ^          |   assigned: committed to a free robot (:meth:`TaskQueue.assign`; its move is
       |          |   being sent), or reserved for a busy robot that will take it when it is free
       |          |   (:meth:`TaskQueue.reserve`; remade at every allocation, so a better robot that
       |          |   frees up first takes it instead)
       +----------+--------- re-queued (its robot was lost, or a move failed) ----+
    any open state -> failed(reason) | canceled(reason)

A task is never dropped: every accepted task ends delivered, failed with the reason or canceled, and a
task whose robot is lost is put back in the queue (:meth:`TaskQueue.requeue`), keeping its place
(acceptance order) and counting the attempt. Lost after loading, the task starts over at its pick-up
(the model does not follow the load itself).

Allocation (:class:`TaskAllocator`): the queued tasks visible to it are the first ``reveal`` (1.5 x the
fleet, rounded up, as in the lifelong benchmark) in serving order (priority, then acceptance), of those
whose earliest start has passed. Every robot that is free now or busy with a task is matched to them at
once by an optimal assignment (omnifleet_core.planning.allocation.match, the lifelong FreeAllocator's)
on the BFS distance to the pick-up from where each robot will be free (a busy robot: from its task's
drop-off, after its remaining travel), with a higher priority always before a lower one and a free
robot always before a busy one. Free robots' matches start; busy robots' matches are reservations
(assigned), remade from scratch every time. A pair task takes the two free robots that can meet at its
pick-up soonest (the smaller of the two robots' larger distance, then the sum); while a pair task heads
the queue, free robots wait for it rather than take later tasks (no starvation of pairs).
:class:`BaselineAllocator` is the obvious rule to measure against: the first free robot (fleet order)
takes the oldest task (acceptance order), ignoring distance and priority. Both skip the tasks they
are told to hold (``held``): a pair task whose carry shares its way with an active pair task's
(:func:`pair_tasks_to_hold`) waits, queued, until that one is done, and does not hold up the tasks
behind it meanwhile.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Collection, Sequence

import numpy as np

from omnifleet_core.planning import Grid
from omnifleet_core.planning.allocation import match
from omnifleet_core.planning.distance import DistanceCache
from omnifleet_core.validation import (MAX_HEADING_RAD, MAX_TEXT_LENGTH, check_number, is_number,
                                       shown)

Cell = tuple[int, int]
MAX_PRIORITY = 100
MAX_EARLIEST_START_S = 86400.0
PAIR_SPACING_CELLS = 2     # the partner waits this many cells beside the pick-up, on robot_a's +y side
HISTORY = 50               # finished tasks kept for /fleet/tasks (the counters count them all)


class TaskState(str, Enum):
    QUEUED = 'queued'
    ASSIGNED = 'assigned'
    TO_PICKUP = 'to_pickup'
    LOADED = 'loaded'
    TO_DROPOFF = 'to_dropoff'
    DELIVERED = 'delivered'
    FAILED = 'failed'
    CANCELED = 'canceled'


WAITING = (TaskState.QUEUED, TaskState.ASSIGNED)              # not started: a robot may still change
ACTIVE = (TaskState.TO_PICKUP, TaskState.LOADED, TaskState.TO_DROPOFF)
FINISHED = (TaskState.DELIVERED, TaskState.FAILED, TaskState.CANCELED)
_NEXT = {TaskState.TO_PICKUP: (TaskState.LOADED,), TaskState.LOADED: (TaskState.TO_DROPOFF,),
         TaskState.TO_DROPOFF: (TaskState.DELIVERED,)}


class TaskError(ValueError):
    """A change the task's state does not allow (the queue is unchanged)."""


@dataclass(frozen=True)
class TaskSpec:
    """What a client asks for: points in the map frame [m, rad] (x, y, theta)."""

    pickup: tuple[float, float, float]
    dropoff: tuple[float, float, float]
    priority: int = 0
    earliest_start_s: float = 0.0
    needs_pair: bool = False
    name: str = ''


def partner_cell(cell: Cell, theta: float) -> Cell:
    """Where a pair task's second robot (robot_b) waits: PAIR_SPACING_CELLS cells on robot_a's +y side
    (robot_a at ``cell`` with heading ``theta``; the direction rounded to the nearest axis)."""
    angle = theta + math.pi / 2
    dx, dy = math.cos(angle), math.sin(angle)
    step = (int(math.copysign(1, dx)), 0) if abs(dx) >= abs(dy) else (0, int(math.copysign(1, dy)))
    return cell[0] + PAIR_SPACING_CELLS * step[0], cell[1] + PAIR_SPACING_CELLS * step[1]


def pair_site_cells(pickup_cell: Cell, pickup_theta: float, dropoff_cell: Cell,
                    dropoff_theta: float) -> set[Cell]:
    """The cells a pair task uses besides its pick-up and drop-off cells, where no other robot
    should be parked: at the pick-up, the partner's waiting cell and the cells up to it, and the cell
    on the other side that the docked pair covers; at the drop-off, the pair's two neighbours along
    its long axis."""
    out = set()
    for cell, theta, reach in ((pickup_cell, pickup_theta, range(-1, PAIR_SPACING_CELLS + 1)),
                               (dropoff_cell, dropoff_theta, range(-1, 2))):
        step = partner_cell((0, 0), theta)
        axis = (step[0] // PAIR_SPACING_CELLS, step[1] // PAIR_SPACING_CELLS)
        out.update((cell[0] + k * axis[0], cell[1] + k * axis[1]) for k in reach)
    return out


def _check_point(point, field_name: str, fits: Grid) -> tuple[str | None, Cell | None]:
    if not isinstance(point, (tuple, list)) or len(point) != 3:
        return f'{field_name}: expected (x, y, theta), got {shown(point)}', None
    x, y, theta = point
    for name, value in (('x', x), ('y', y), ('theta', theta)):
        if not is_number(value):
            return f'{field_name}.{name}: expected a number, got {shown(value)}', None
        if not math.isfinite(value):
            return f'{field_name}.{name}: not a finite number ({value})', None
    width, height = fits.width * fits.cell_size_m, fits.height * fits.cell_size_m
    if not (0.0 <= x < width and 0.0 <= y < height):
        return (f'{field_name}: ({x:g}, {y:g}) m is outside the map ({width:g} x {height:g} m)',
                None)
    reason = check_number(theta, f'{field_name}.theta', -MAX_HEADING_RAD, MAX_HEADING_RAD, 'rad',
                          'two turns either way')
    if reason:
        return reason, None
    cell = fits.world_to_cell(x, y)
    if not fits.is_free(cell):
        return (f'{field_name}: ({x:g}, {y:g}) m is in cell {cell}, which is an obstacle (or too '
                f'narrow for the robot)'), None
    return None, cell


def check_task(spec: TaskSpec, fits: Grid, cache: DistanceCache,
               robot_cells: list[Cell] = ()) -> tuple[str | None, Cell | None, Cell | None]:
    """(why the task cannot be accepted or None, pick-up cell, drop-off cell). ``fits``: the cells a
    robot fits in (the inflated map); ``robot_cells``: where the fleet's robots stand (the pick-up must
    be reachable from one of them, when any is known). Each reason names the field."""
    reason, pick = _check_point(spec.pickup, 'pickup', fits)
    if reason:
        return reason, None, None
    reason, drop = _check_point(spec.dropoff, 'dropoff', fits)
    if reason:
        return reason, None, None
    if pick == drop:
        return (f'dropoff: cell {drop} is the pick-up cell; a task must carry its load somewhere '
                f'else'), None, None
    if isinstance(spec.priority, bool) or not isinstance(spec.priority, (int, np.integer)):
        return f'priority: expected an integer, got {shown(spec.priority)}', None, None
    if not 0 <= spec.priority <= MAX_PRIORITY:
        return (f'priority: {spec.priority} is outside 0..{MAX_PRIORITY} (higher first)', None,
                None)
    reason = check_number(spec.earliest_start_s, 'earliest_start_s', 0.0, MAX_EARLIEST_START_S, 's',
                          'seconds after acceptance')
    if reason:
        return reason, None, None
    if not isinstance(spec.name, str) or len(spec.name) > MAX_TEXT_LENGTH:
        return f'name: at most {MAX_TEXT_LENGTH} characters, got {shown(spec.name)}', None, None
    if any(not ch.isprintable() for ch in spec.name):
        return f'name: only printable characters, got {shown(spec.name)}', None, None
    to_drop = cache.to(drop)
    if to_drop[fits.index(pick)] < 0:
        return (f'dropoff: cell {drop} cannot be reached from the pick-up cell {pick} (another part '
                f'of the map)'), None, None
    if robot_cells and all(to_drop[fits.index(c)] < 0 for c in robot_cells if fits.in_bounds(c)):
        return f'pickup: cell {pick} cannot be reached by any robot of the fleet', None, None
    if spec.needs_pair:
        # robot_b waits beside the pick-up; the pair (its reference point midway between the two, its
        # long axis along robot_a's y) covers the drop-off cell and its neighbours along that axis.
        side = partner_cell((0, 0), spec.dropoff[2])
        side = (side[0] // PAIR_SPACING_CELLS, side[1] // PAIR_SPACING_CELLS)
        at_pick = partner_cell((0, 0), spec.pickup[2])
        at_pick = (at_pick[0] // PAIR_SPACING_CELLS, at_pick[1] // PAIR_SPACING_CELLS)
        for field_name, cell, what in (
                ('pickup', partner_cell(pick, spec.pickup[2]), f'{PAIR_SPACING_CELLS} cells on the '
                 f'left of heading {spec.pickup[2]:g} rad from cell {pick}, where the second robot '
                 f'waits'),
                ('pickup', (pick[0] + at_pick[0], pick[1] + at_pick[1]), f'beside cell {pick}, '
                 f'which the docked pair covers and the second robot crosses to dock'),
                ('pickup', (pick[0] - at_pick[0], pick[1] - at_pick[1]), f'beside cell {pick}, '
                 f'which the docked pair covers'),
                ('dropoff', (drop[0] + side[0], drop[1] + side[1]), f'beside cell {drop}, which the '
                 f'pair covers there'),
                ('dropoff', (drop[0] - side[0], drop[1] - side[1]), f'beside cell {drop}, which the '
                 f'pair covers there')):
            if not fits.in_bounds(cell) or not fits.is_free(cell):
                return (f'{field_name}: a pair task needs cell {cell} ({what}) free, and it is not',
                        None, None)
            if to_drop[fits.index(cell)] < 0:
                return f'{field_name}: cell {cell} ({what}) cannot be reached', None, None
    return None, pick, drop


@dataclass
class Task:
    id: str
    spec: TaskSpec
    pickup_cell: Cell
    dropoff_cell: Cell
    accepted_s: float
    seq: int                                # acceptance order
    state: TaskState = TaskState.QUEUED
    robots: tuple[str, ...] = ()
    detail: str = ''
    attempts: int = 0                       # times it was started by a robot
    assigned_s: float = -1.0                # first started [s, the queue's clock]
    loaded_s: float = -1.0
    ended_s: float = -1.0
    history: list = field(default_factory=list)   # (time, state, robots, detail)
    committed: bool = False                 # assigned to a free robot (not a reservation)

    @property
    def priority(self) -> int:
        return self.spec.priority

    @property
    def ready_s(self) -> float:
        """When it may start."""
        return self.accepted_s + float(self.spec.earliest_start_s)

    @property
    def open(self) -> bool:
        return self.state not in FINISHED


class TaskQueue:
    """Every task the fleet accepted, by id; the one place task states change (each change checked)."""

    def __init__(self, history: int = HISTORY):
        self.tasks: dict[str, Task] = {}
        self._seq = 0
        self._history = history
        self.counts = {s: 0 for s in FINISHED}

    def add(self, task_id: str, spec: TaskSpec, pickup_cell: Cell, dropoff_cell: Cell,
            now: float) -> Task:
        if task_id in self.tasks:
            raise TaskError(f'task {task_id}: already in the queue')
        task = Task(task_id, spec, pickup_cell, dropoff_cell, now, self._seq)
        self._seq += 1
        task.history.append((now, task.state, (), 'accepted'))
        self.tasks[task_id] = task
        return task

    def get(self, task_id: str) -> Task:
        try:
            return self.tasks[task_id]
        except KeyError:
            raise TaskError(f'task {task_id}: not in the queue') from None

    @staticmethod
    def order(task: Task) -> tuple:
        """Serving order: higher priority first, then acceptance."""
        return -task.priority, task.seq

    def waiting(self, now: float | None = None) -> list[Task]:
        """Queued and assigned (not started) tasks in serving order; with ``now``, only the ready ones."""
        out = [t for t in self.tasks.values() if t.state in WAITING
               and (now is None or t.ready_s <= now)]
        return sorted(out, key=self.order)

    def active(self) -> list[Task]:
        return sorted((t for t in self.tasks.values() if t.state in ACTIVE), key=lambda t: t.seq)

    def open_tasks(self) -> list[Task]:
        """Every open task: waiting ones in serving order, then the active ones."""
        return self.waiting() + self.active()

    def finished(self) -> list[Task]:
        return sorted((t for t in self.tasks.values() if t.state in FINISHED),
                      key=lambda t: (t.ended_s, t.seq))

    def queue_position(self, task_id: str) -> int:
        """How many waiting tasks are served before it (0 = next)."""
        task = self.get(task_id)
        return sum(1 for t in self.waiting() if not t.committed and self.order(t) < self.order(task))

    def busy_robots(self) -> dict[str, Task]:
        """robot -> the task it serves (active, or committed to it)."""
        return {r: t for t in self.tasks.values() if t.state in ACTIVE or t.committed
                for r in t.robots}

    def _set(self, task: Task, state: TaskState, now: float, robots=None, detail: str = '') -> None:
        task.state = state
        if state is not TaskState.ASSIGNED:
            task.committed = False
        if robots is not None:
            task.robots = tuple(robots)
        task.detail = detail
        task.history.append((now, state, task.robots, detail))

    def reserve(self, reservations: dict[str, str], now: float) -> None:
        """Waiting tasks named in ``reservations`` (task id -> busy robot) become assigned to it; every
        other assigned task goes back to queued (a reservation lasts until the next allocation)."""
        for task in self.waiting():
            if task.committed:
                continue
            robot = reservations.get(task.id)
            if robot is not None:
                if task.state is not TaskState.ASSIGNED or task.robots != (robot,):
                    self._set(task, TaskState.ASSIGNED, now, (robot,), f'reserved for {robot}')
            elif task.state is TaskState.ASSIGNED:
                self._set(task, TaskState.QUEUED, now, (), 'its reservation was given up')

    def assign(self, task_id: str, robots, now: float) -> Task:
        """The task is committed to free robot(s): they will set off for the pick-up."""
        task = self.get(task_id)
        if task.state not in WAITING or task.committed:
            raise TaskError(f'task {task_id}: cannot be assigned while {task.state.value}'
                            + (f' to {", ".join(task.robots)}' if task.committed else ''))
        busy = self.busy_robots()
        for r in robots:
            if r in busy:
                raise TaskError(f'task {task_id}: {r} already serves task {busy[r].id}')
        task.attempts += 1
        if task.assigned_s < 0:
            task.assigned_s = now
        self._set(task, TaskState.ASSIGNED, now, robots, f'assigned to {", ".join(robots)}')
        task.committed = True
        return task

    def start(self, task_id: str, now: float, detail: str = '') -> Task:
        """The committed robot(s) set off for the pick-up (their move was accepted)."""
        task = self.get(task_id)
        if task.state is not TaskState.ASSIGNED or not task.committed:
            raise TaskError(f'task {task_id}: cannot start while {task.state.value} (not committed)')
        self._set(task, TaskState.TO_PICKUP, now, None, detail)
        return task

    def advance(self, task_id: str, state: TaskState, now: float, detail: str = '') -> Task:
        """to_pickup -> loaded -> to_dropoff -> delivered."""
        task = self.get(task_id)
        if state not in _NEXT.get(task.state, ()):
            raise TaskError(f'task {task_id}: cannot go from {task.state.value} to {state.value}')
        if state is TaskState.LOADED and task.loaded_s < 0:
            task.loaded_s = now
        if state is TaskState.DELIVERED:
            self._end(task, state, now, detail)
        else:
            self._set(task, state, now, None, detail)
        return task

    def _end(self, task: Task, state: TaskState, now: float, detail: str) -> None:
        task.ended_s = now
        self._set(task, state, now, None, detail)
        self.counts[state] += 1
        done = self.finished()
        for old in done[:max(0, len(done) - self._history)]:
            del self.tasks[old.id]

    def fail(self, task_id: str, reason: str, now: float) -> Task:
        task = self.get(task_id)
        if not task.open:
            raise TaskError(f'task {task_id}: already {task.state.value}')
        self._end(task, TaskState.FAILED, now, reason)
        return task

    def cancel(self, task_id: str, now: float, reason: str = 'canceled by its client') -> Task:
        task = self.get(task_id)
        if not task.open:
            raise TaskError(f'task {task_id}: already {task.state.value}')
        self._end(task, TaskState.CANCELED, now, reason)
        return task

    def requeue(self, task_id: str, reason: str, now: float) -> Task:
        """An active task whose robot was lost (or whose move failed) waits again, in its place."""
        task = self.get(task_id)
        if task.state not in ACTIVE and not task.committed:
            raise TaskError(f'task {task_id}: cannot be re-queued while {task.state.value}')
        self._set(task, TaskState.QUEUED, now, (), reason)
        return task

    def robot_lost(self, robot: str, reason: str, now: float) -> list[Task]:
        """Every task ``robot`` serves or is reserved for goes back to the queue; returns them."""
        out = []
        for task in list(self.tasks.values()):
            if robot in task.robots and (task.state in ACTIVE or task.committed):
                out.append(self.requeue(task.id, f'{robot} was lost: {reason}', now))
            elif robot in task.robots and task.state is TaskState.ASSIGNED:
                self._set(task, TaskState.QUEUED, now, (), f'{robot} was lost: {reason}')
                out.append(task)
        return out


@dataclass(frozen=True)
class RobotView:
    """A robot as the allocator sees it: ``free`` now at ``cell``, or busy with a task until it is free
    at ``free_cell`` after ``remaining`` more cells of travel."""

    name: str
    cell: Cell
    free: bool
    free_cell: Cell | None = None
    remaining: int = 0


@dataclass
class Allocation:
    start: dict[str, tuple[str, ...]] = field(default_factory=dict)   # task id -> its robot(s), now
    reserve: dict[str, str] = field(default_factory=dict)            # task id -> busy robot


def best_pair(cache: DistanceCache, grid: Grid, task: Task, free: list[RobotView]
              ) -> tuple[str, str] | None:
    """The two free robots that can meet at the task's pick-up soonest: robot_a to the pick-up cell,
    robot_b to its partner cell; the smallest larger distance of the two, then the smallest sum."""
    if len(free) < 2:
        return None
    to_a = cache.to(task.pickup_cell)
    to_b = cache.to(partner_cell(task.pickup_cell, task.spec.pickup[2]))
    best = None
    for a in free:
        da = to_a[grid.index(a.cell)]
        if da < 0:
            continue
        for b in free:
            db = to_b[grid.index(b.cell)]
            if b is a or db < 0:
                continue
            key = (max(da, db), da + db, a.name, b.name)
            if best is None or key < best[0]:
                best = (key, (a.name, b.name))
    return best[1] if best else None


def pair_tasks_to_hold(waiting: Sequence[tuple[str, set]], started: dict[str, set]) -> dict[str, str]:
    """{waiting pair task: the pair task it waits for}. ``waiting``: (task id, the cells its dock and
    carry take) of the waiting pair tasks in serving order; ``started``: the same of the started
    ones. A waiting pair task whose way shares a cell with a started one's, or with an earlier
    waiting one's (the earlier one starts first, held or not), waits. A docked pair is two cells long and cannot
    turn into a one-cell cross aisle: two pairs whose carries meet in one aisle cannot pass each
    other (a 20-robot shift had two carries head-on in one aisle re-tried for 10 minutes)."""
    out = {}
    ahead = dict(started)
    for task_id, way in waiting:
        other = next((o for o, o_way in ahead.items() if way & o_way), None)
        if other is not None:
            out[task_id] = other
        ahead[task_id] = way         # held or not, it goes before the later ones on its way
    return out


class TaskAllocator:
    """Distance- and priority-aware allocation with reservations (see the module docstring)."""

    name = 'nearest'

    def __init__(self, grid: Grid, cache: DistanceCache | None = None, reveal_factor: float = 1.5):
        self.grid = grid
        self.cache = cache if cache is not None else DistanceCache(grid)
        self.reveal_factor = reveal_factor
        cells = grid.width * grid.height + 1
        self._priority_weight = cells                          # any priority step beats any distance
        self._busy_penalty = (MAX_PRIORITY + 2) * cells + 2 * cells  # and being free beats any priority

    def allocate(self, queue: TaskQueue, robots: list[RobotView], now: float,
                 held: Collection[str] = ()) -> Allocation:
        """The tasks to start and to reserve now; the task ids in ``held`` wait."""
        out = Allocation()
        waiting = [t for t in queue.waiting(now) if not t.committed and t.id not in held]
        free = [r for r in robots if r.free]
        # Pair tasks at the head of the queue take two free robots (or hold them until two are free).
        while waiting and waiting[0].spec.needs_pair:
            pair = best_pair(self.cache, self.grid, waiting[0], free)
            if pair is None:
                return out          # free robots wait for the pair task at the head
            out.start[waiting[0].id] = pair
            free = [r for r in free if r.name not in pair]
            waiting = waiting[1:]
        singles = [t for t in waiting if not t.spec.needs_pair]
        busy = [r for r in robots if not r.free and r.free_cell is not None]
        candidates = free + busy
        if not singles or not free:
            return out
        reveal = max(1, math.ceil(self.reveal_factor * len(robots)))
        visible = singles[:reveal]
        grid = self.grid
        start = [grid.index(r.cell if r.free else r.free_cell) for r in candidates]
        offset = [0 if r.free else self._busy_penalty + int(r.remaining) for r in candidates]
        task_cost = [(MAX_PRIORITY - t.priority) * self._priority_weight for t in visible]
        rows, cols = match(self.cache, start, offset, [t.pickup_cell for t in visible], task_cost)
        for r, c in zip(rows, cols):
            robot, task = candidates[r], visible[c]
            if robot.free:
                out.start[task.id] = (robot.name,)
            else:
                out.reserve[task.id] = robot.name
        return out


class BaselineAllocator:
    """The first free robot (fleet order) takes the oldest ready task (acceptance order); a pair task
    the first two free robots."""

    name = 'baseline'

    def __init__(self, grid: Grid | None = None, cache: DistanceCache | None = None):
        pass

    def allocate(self, queue: TaskQueue, robots: list[RobotView], now: float,
                 held: Collection[str] = ()) -> Allocation:
        out = Allocation()
        free = [r.name for r in robots if r.free]
        for task in sorted((t for t in queue.waiting(now) if not t.committed and t.id not in held),
                           key=lambda t: t.seq):
            need = 2 if task.spec.needs_pair else 1
            if len(free) < need:
                break
            out.start[task.id] = tuple(free[:need])
            free = free[need:]
        return out


def travel_remaining(cache: DistanceCache, grid: Grid, task: Task, robot_cell: Cell) -> int:
    """Cells of travel left for a robot at ``robot_cell`` on ``task`` until it is free (at the drop-off):
    to the pick-up first unless loaded."""
    to_drop = cache.to(task.dropoff_cell)
    if task.state in (TaskState.LOADED, TaskState.TO_DROPOFF):
        return max(0, to_drop[grid.index(robot_cell)])
    to_pick = cache.to(task.pickup_cell)
    return max(0, to_pick[grid.index(robot_cell)]) + max(0, to_drop[grid.index(task.pickup_cell)])


__all__ = ['ACTIVE', 'Allocation', 'BaselineAllocator', 'FINISHED', 'MAX_EARLIEST_START_S',
           'MAX_PRIORITY', 'PAIR_SPACING_CELLS', 'RobotView', 'Task', 'TaskAllocator', 'TaskError',
           'TaskQueue', 'TaskSpec', 'TaskState', 'WAITING', 'best_pair', 'check_task',
           'partner_cell', 'travel_remaining']
