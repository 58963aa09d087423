"""Task allocation for lifelong operation: which agent serves which errand, step by step.

A task is one errand cell (League of Robot Runners 2023 rules): it is done when its assigned agent stands
on the cell. Tasks are revealed in file order. Both allocators keep the same records
(:class:`Assignment`, one per committed task, in commit order) and follow the same step rule, called once
per step with the agents' cells at that step (:meth:`Allocator.update`):

1. an agent standing on its task's cell completes it (``completed_step`` = this step);
2. agents without a task (just finished, or idle) may get one: at most one new task per agent per step
   (a task whose cell is where its agent already stands is therefore completed at once and the agent's
   next task comes the step after).

``fixed`` (:class:`FixedAllocator`, the competition's 2023 rule): agent i starts with task i; an agent
that finishes takes the next unassigned task in file order (agents finishing at one step in index order).

``free`` (:class:`FreeAllocator`): the next ``reveal`` tasks not yet committed are visible. Whenever
some agent is free, the allocator matches all agents to visible tasks at once (an optimal assignment,
:func:`scipy.optimize.linear_sum_assignment`) on the travel distance from where each agent will be free:
a free agent from its cell, a busy agent from its current task's cell, after its remaining distance there.
Free agents' matches are committed (the agent starts at once); busy agents' matches are reservations
only, remade from scratch at the next matching, so a reserved task goes to a better agent that frees up
first. A busy agent's match costs an extra constant so that, when fewer tasks than agents are visible,
free agents are served first.

Distances are 4-connected BFS distances (:class:`~.distance.DistanceCache`), congestion ignored.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy.optimize import linear_sum_assignment  # imported here: not inside the first timed step

from .distance import DistanceCache
from .grid import Cell, Grid


class AssignmentRule(str, Enum):
    """How tasks are given to agents (see the module docstring)."""

    FIXED = 'fixed'
    FREE = 'free'


@dataclass
class Assignment:
    """Task ``task`` (index in the task file) committed to ``agent`` at ``assigned_step``; done at
    ``completed_step`` (None while not done)."""

    task: int
    agent: int
    assigned_step: int
    completed_step: int | None = None

    def to_json_dict(self) -> dict:
        return {'task': self.task, 'agent': self.agent, 'assigned_step': self.assigned_step,
                'completed_step': self.completed_step}


class Allocator:
    """The step rule shared by both allocators; subclasses choose the tasks of free agents."""

    rule: AssignmentRule

    def __init__(self, grid: Grid, tasks: list[Cell], n_agents: int, cache: DistanceCache | None = None):
        self.grid = grid
        self.tasks = list(tasks)
        self._task_index = [grid.index(c) for c in self.tasks]
        self.n_agents = n_agents
        self.cache = cache if cache is not None else DistanceCache(grid)
        self.assignments: list[Assignment] = []
        self.current: list[Assignment | None] = [None] * n_agents
        self._last_assigned = [-1] * n_agents

    @property
    def tasks_completed(self) -> int:
        return sum(1 for a in self.assignments if a.completed_step is not None)

    def goals(self) -> list[Cell | None]:
        """Each agent's current goal cell (its task's cell), None for an idle agent."""
        return [self.tasks[a.task] if a is not None else None for a in self.current]

    def complete(self, step: int, positions: list[Cell]) -> None:
        """Rule 1: agents standing on their task's cell at ``step`` complete it."""
        for agent, a in enumerate(self.current):
            if a is not None and positions[agent] == self.tasks[a.task]:
                a.completed_step = step
                self.current[agent] = None

    def update(self, step: int, positions: list[Cell]) -> list[Cell | None]:
        """Apply the step rule at ``step`` (agents at ``positions``) and return each agent's goal."""
        self.complete(step, positions)
        free = [i for i, a in enumerate(self.current) if a is None and self._last_assigned[i] < step]
        if free:
            self._assign(step, free, positions)
        self.complete(step, positions)  # a task on the agent's own cell is done at once
        return self.goals()

    def _commit(self, step: int, agent: int, task: int) -> None:
        a = Assignment(task, agent, step)
        self.assignments.append(a)
        self.current[agent] = a
        self._last_assigned[agent] = step

    def _assign(self, step: int, free: list[int], positions: list[Cell]) -> None:
        raise NotImplementedError


class FixedAllocator(Allocator):
    """Free agents, in index order, take the next unassigned tasks in file order."""

    rule = AssignmentRule.FIXED

    def __init__(self, grid: Grid, tasks: list[Cell], n_agents: int, cache: DistanceCache | None = None):
        super().__init__(grid, tasks, n_agents, cache)
        self._next = 0

    def _assign(self, step: int, free: list[int], positions: list[Cell]) -> None:
        for agent in free:
            if self._next >= len(self.tasks):
                return
            self._commit(step, agent, self._next)
            self._next += 1


BUSY_PENALTY = 1_000_000
"""Extra cost of matching a busy agent (a reservation) in :class:`FreeAllocator`: free agents first."""


class FreeAllocator(Allocator):
    """Optimal matching of all agents to the visible tasks from where each agent will be free."""

    rule = AssignmentRule.FREE

    def __init__(self, grid: Grid, tasks: list[Cell], n_agents: int, reveal: int,
                 cache: DistanceCache | None = None):
        super().__init__(grid, tasks, n_agents, cache)
        if reveal < 1:
            raise ValueError(f'reveal: must be >= 1 visible task, got {reveal}')
        self.reveal = int(reveal)
        self._pool: list[int] = []      # visible, uncommitted task indices, in file order
        self._next = 0                  # first task never made visible
        self.reserved: dict[int, int] = {}  # busy agent -> task reserved for it at the last matching

    def visible(self) -> list[int]:
        """The next ``reveal`` uncommitted tasks in file order (task indices)."""
        while len(self._pool) < self.reveal and self._next < len(self.tasks):
            self._pool.append(self._next)
            self._next += 1
        return self._pool

    def _assign(self, step: int, free: list[int], positions: list[Cell]) -> None:
        pool = self.visible()
        if not pool:
            return
        grid = self.grid
        agents = list(range(self.n_agents))
        free_set = set(free)
        start_cell = np.empty(len(agents), dtype=np.intp)   # where each agent will be free
        offset = np.zeros(len(agents), dtype=np.int64)      # when (steps from now), + penalty if busy
        for k, agent in enumerate(agents):
            here = grid.index(positions[agent])
            if agent in free_set:
                start_cell[k] = here
                continue
            a = self.current[agent]  # not free: it holds a task
            goal = self._task_index[a.task]
            start_cell[k] = goal
            offset[k] = BUSY_PENALTY + self.cache.to(self.tasks[a.task])[here]
        rows, cols = match(self.cache, start_cell, offset, [self.tasks[t] for t in pool])
        self.reserved = {}
        taken = set()
        for r, c in zip(rows, cols):
            agent, task = agents[r], pool[c]
            if agent in free_set:
                self._commit(step, agent, task)
                taken.add(task)
            else:
                self.reserved[agent] = task
        if taken:
            self._pool = [t for t in pool if t not in taken]


def match(cache: DistanceCache, start_cell, offset, task_cells: list[Cell], task_cost=None):
    """The optimal assignment of agents to tasks (:func:`scipy.optimize.linear_sum_assignment`):
    agent k is free at grid index ``start_cell[k]`` after ``offset[k]`` (steps, plus any penalty);
    its cost for task j is that plus the BFS distance from there to ``task_cells[j]`` (an unreachable
    task costs ``BUSY_PENALTY // 2``), plus ``task_cost[j]`` if given. Returns (rows, cols) as lists:
    agent ``rows[i]`` gets task ``cols[i]``; min(agents, tasks) pairs. Shared by :class:`FreeAllocator`
    and the fleet's task allocator (omnifleet_core.fleet.tasks)."""
    start_cell = np.asarray(start_cell, dtype=np.intp)
    cache.prefetch(list(task_cells))
    cost = np.empty((len(start_cell), len(task_cells)), dtype=np.int64)
    for j, cell in enumerate(task_cells):
        table = np.frombuffer(cache.to(cell), dtype=np.int32)
        cost[:, j] = table[start_cell]
    cost[cost < 0] = BUSY_PENALTY // 2  # unreachable (the run checks reachability up front)
    cost += np.asarray(offset, dtype=np.int64)[:, None]
    if task_cost is not None:
        cost += np.asarray(task_cost, dtype=np.int64)[None, :]
    rows, cols = linear_sum_assignment(cost)
    return rows.tolist(), cols.tolist()


def make_allocator(rule: str | AssignmentRule, grid: Grid, tasks: list[Cell], n_agents: int,
                   reveal: int, cache: DistanceCache | None = None) -> Allocator:
    """The allocator of ``rule`` ('fixed' or 'free')."""
    try:
        rule = AssignmentRule(rule)
    except ValueError:
        raise ValueError(f'assignment: {rule!r} unknown; choose fixed or free') from None
    if rule is AssignmentRule.FIXED:
        return FixedAllocator(grid, tasks, n_agents, cache)
    return FreeAllocator(grid, tasks, n_agents, reveal, cache)
