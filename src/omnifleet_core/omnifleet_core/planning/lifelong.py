"""Lifelong multi-agent path finding: agents get a new errand as they reach the old one.

Rolling-horizon planning one step at a time with PIBT (Okumura et al., "Priority Inheritance with
Backtracking for Iterative Multi-agent Path Finding", AIJ 2022; the core of the League of Robot Runners
2023 winning entries), the PIBT of the LaCAM planner (:mod:`.lacam`) without its swap manoeuvre: that
manoeuvre assumes fixed, distinct goals; with goals that change, idle agents and two tasks on one cell it
sent groups of agents back and forth in the one-cell aisles (measured with ``run_lifelong`` and
``_PIBT.use_swap`` on and off: warehouse_small, 200 agents, 1000 steps, fixed: 3657 tasks with it, 3957
without; on the tests' small warehouse, 25 agents, free: an agent stuck for over 100 steps with it, none
without). Every step each agent moves to a 4-neighbour or waits; no two agents share a cell or swap.
Priority of an agent = steps since it got its current goal (+ a fraction for its distance to the goal,
fixed with the goal): the agent waiting longest wins conflicts; PIBT gives the highest-priority agent its
preferred cell (the agents in the way are pushed recursively), and a waiting agent's priority grows
until it is that agent, so none waits for ever in practice. An idle agent (no task) has the lowest
priority and only moves to make room.

For the ROS fleet (one call per step, any goals at any time)::

    planner = LifelongPlanner(grid)                  # keep it: distance tables and priorities persist
    moves = planner.step(positions, goals, deadline) # cells now, goal cell or None per agent
    if moves is None: ...the step missed its deadline: every agent waits...

For the benchmark, :func:`run_lifelong` plays a League of Robot Runners instance (``.agents``/``.tasks``
files: :func:`load_agents`, :func:`load_tasks`) with an allocator of :mod:`.allocation` and returns a
:class:`LifelongResult` (the JSON of ``omnifleet lifelong``). :mod:`.lifelong_check` validates it
independently.
"""
from __future__ import annotations

import math
import random
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .allocation import Assignment, make_allocator
from .clock import now, use_clock
from .distance import DistanceCache, connected_components
from .grid import Cell, Grid, MapFormatError
from .lacam import _PIBT


class LifelongInputError(ValueError):
    """A lifelong instance that cannot be run; the message names the file or field and the problem."""


# ----- League of Robot Runners 2023 files ------------------------------------------------------------
def _read_cells(path: Path, grid: Grid, what: str) -> list[Cell]:
    """A count line, then one cell ``row * width + col`` per line; each cell on the map and free."""
    try:
        text = Path(path).read_text(encoding='ascii')
    except (OSError, UnicodeDecodeError) as exc:
        raise LifelongInputError(f'{path}: cannot read {what} file ({exc})') from None
    lines = [(n, ln.strip()) for n, ln in enumerate(text.splitlines(), start=1) if ln.strip()]
    if not lines:
        raise LifelongInputError(f'{path}: empty {what} file (expected a count line)')
    values = []
    for n, ln in lines:
        try:
            values.append(int(ln))
        except ValueError:
            raise LifelongInputError(f'{path}: line {n}: expected one integer, got {ln!r}') from None
    count, cells = values[0], values[1:]
    if count != len(cells):
        raise LifelongInputError(f'{path}: the first line says {count} {what}s, the file has {len(cells)}')
    if not cells:
        raise LifelongInputError(f'{path}: no {what}s')
    size = grid.width * grid.height
    out = []
    for k, v in enumerate(cells):
        line = lines[k + 1][0]
        if not 0 <= v < size:
            raise LifelongInputError(f'{path}: line {line}: {what} {k}: cell {v} is off the '
                                     f'{grid.width} x {grid.height} map (0..{size - 1})')
        row, col = divmod(v, grid.width)
        if grid.blocked[row, col]:
            raise LifelongInputError(f'{path}: line {line}: {what} {k}: cell {v} (col {col}, row {row}) '
                                     f'is blocked')
        out.append((col, row))
    return out


def load_agents(path: str | Path, grid: Grid) -> list[Cell]:
    """Start cells ``(col, row)`` of a ``.agents`` file."""
    return _read_cells(Path(path), grid, 'agent')


def load_tasks(path: str | Path, grid: Grid) -> list[Cell]:
    """Errand cells ``(col, row)`` of a ``.tasks`` file, in file order."""
    return _read_cells(Path(path), grid, 'task')


def check_instance(grid: Grid, starts: list[Cell], tasks: list[Cell]) -> None:
    """Raise :class:`LifelongInputError` for shared starts or a task or start another agent cannot reach."""
    seen: dict[Cell, int] = {}
    for i, s in enumerate(starts):
        if s in seen:
            raise LifelongInputError(f'agents {seen[s]} and {i} start on the same cell {s}')
        seen[s] = i
    label = connected_components(grid)
    part = label[grid.index(starts[0])]
    for i, s in enumerate(starts):
        if label[grid.index(s)] != part:
            raise LifelongInputError(f'agent {i} at {s} cannot reach agent 0 at {starts[0]} (another part '
                                     f'of the map): any of them may get any task')
    for k, c in enumerate(tasks):
        if label[grid.index(c)] != part:
            raise LifelongInputError(f'task {k} at {c} is unreachable from the agents\' part of the map')


# ----- the step planner ------------------------------------------------------------------------------
class LifelongPlanner:
    """One-step PIBT for agents whose goals may change at any step (see the module docstring).

    ``step`` keeps, per agent, how long it has had its current goal; keep one object for the run.
    ``core``: 'native' (default) runs the step in the compiled planning core (:mod:`.native`, the same
    rules, its own distance tables and random stream); 'python' is the reference written here, which
    the tests compare the core against.
    """

    def __init__(self, grid: Grid, cache: DistanceCache | None = None, seed: int = 0, core: str = 'native'):
        if core not in ('native', 'python'):
            raise ValueError(f"core: expected 'native' or 'python', got {core!r}")
        self.grid = grid
        self.core = core
        if core == 'native':
            from . import native
            self._native = native.load().Lifelong(native.free_cells(grid), grid.width, grid.height,
                                                  int(seed) & 0xFFFFFFFF)
            return
        self.cache = cache if cache is not None else DistanceCache(grid)
        if self.cache.grid is not grid:
            raise ValueError('cache: made for another grid object')
        self._rng = random.Random(seed)
        self._pibt = _PIBT(grid.neighbour_table(), [], (), grid.width * grid.height, self._rng)
        self._pibt.use_swap = False  # see the module docstring
        self._goals: list[int | None] = []
        self._age: list[int] = []
        self._tie: list[float] = []
        self._span = float(grid.width + grid.height) * 4.0

    def step(self, positions: list[Cell], goals: list[Cell | None],
             deadline: float | None = None) -> list[Cell] | None:
        """The cells of every agent at the next step (a 4-neighbour or the same cell each).

        ``positions``: each agent's cell now (distinct free cells); ``goals``: each agent's goal cell, or
        None for an idle agent (it stays unless it must make room). Returns None if ``deadline`` (a
        :func:`.clock.now` reading) has passed when the plan is ready: then every agent must wait.
        """
        grid = self.grid
        n = len(positions)
        if len(goals) != n:
            raise ValueError(f'goals: {len(goals)} given for {n} agents')
        q_from = [grid.index(p) for p in positions]
        goal_idx = [grid.index(g) if g is not None else None for g in goals]
        if self.core == 'native':
            _ok, q_to = self._native.step(q_from, [-1 if g is None else g for g in goal_idx])
        else:
            q_to = self._python_step(tuple(q_from), goal_idx, positions, goals)
        if deadline is not None and now() > deadline:
            return None
        return [grid.cell_of(v) for v in q_to]

    def _python_step(self, q_from: tuple[int, ...], goal_idx: list[int | None], positions: list[Cell],
                     goals: list[Cell | None]) -> tuple[int, ...]:
        n = len(q_from)
        if len(self._goals) != n:
            self._goals = [None] * n
            self._age = [0] * n
            self._tie = [0.0] * n
        need = [g for g, gi in zip(goals, goal_idx) if gi is not None]
        need += [p for p, gi in zip(positions, goal_idx) if gi is None]
        self.cache.prefetch(need)
        dists, targets, prio = [], [], []
        for i in range(n):
            gi = goal_idx[i]
            table = self.cache.to(goals[i]) if gi is not None else self.cache.to(positions[i])
            if gi != self._goals[i]:
                self._goals[i] = gi
                self._age[i] = 0
                # the fraction is fixed with the goal: priorities that flip between two agents of the
                # same age as they move would make them push each other back and forth for ever
                self._tie[i] = min(0.99, table[q_from[i]] / self._span) + 0.0099 * self._rng.random()
            else:
                self._age[i] += 1
            dists.append(table)
            if gi is None:
                targets.append(q_from[i])
                prio.append(-1.0 + self._tie[i] / 10.0)
            else:
                targets.append(gi)
                prio.append(self._age[i] + self._tie[i])
        order = sorted(range(n), key=prio.__getitem__, reverse=True)
        pibt = self._pibt
        pibt.dists = dists
        pibt.goals = tuple(targets)
        q_to = pibt.step(q_from, order, ())
        return q_from if q_to is None else q_to  # None: PIBT could not complete the step: all wait

    def prefetch(self, goals: list[Cell]) -> None:
        """Make the distance tables to ``goals`` now (before the steps that need them)."""
        if self.core == 'native':
            self._native.prefetch([self.grid.index(g) for g in goals])
        else:
            self.cache.prefetch(goals)


# ----- a whole run -----------------------------------------------------------------------------------
@dataclass
class LifelongResult:
    """A lifelong run (the JSON of ``omnifleet lifelong``, :meth:`to_json_dict`).

    ``paths[i]``: agent i's cell (col, row) at every step 0..steps; ``planning_times_s``: per step, the
    allocation plus the planning [s] on the run's clock; ``timeouts``: steps whose plan missed the step
    time limit (every agent waited).
    """

    steps: int
    assignment: str
    reveal: int
    step_time_limit_s: float
    paths: list[list[Cell]]
    assignments: list[Assignment]
    planning_times_s: list[float]
    timeouts: int
    preprocessing_s: float
    tasks_total: int
    extra: dict = field(default_factory=dict)

    @property
    def tasks_completed(self) -> int:
        return sum(1 for a in self.assignments if a.completed_step is not None)

    @property
    def throughput(self) -> float:
        """Tasks completed per step."""
        return self.tasks_completed / self.steps if self.steps else 0.0

    def planning_time_summary(self) -> dict:
        times = sorted(self.planning_times_s)
        if not times:
            return {'p50': 0.0, 'p99': 0.0, 'max': 0.0}
        p99 = times[min(len(times) - 1, math.ceil(0.99 * len(times)) - 1)]
        return {'p50': statistics.median(times), 'p99': p99, 'max': times[-1]}

    def to_json_dict(self) -> dict:
        return {
            'tasks_completed': self.tasks_completed,
            'steps': self.steps,
            'throughput': self.throughput,
            'planning_time_s': self.planning_time_summary(),
            'timeouts': self.timeouts,
            'assignment': self.assignment,
            'reveal': self.reveal,
            'team': len(self.paths),
            'step_time_limit_s': self.step_time_limit_s,
            'preprocessing_s': self.preprocessing_s,
            'tasks_total': self.tasks_total,
            **self.extra,
            'paths': [[[int(c[0]), int(c[1])] for c in p] for p in self.paths],
            'assignments': [a.to_json_dict() for a in self.assignments],
        }


def default_reveal(team: int) -> int:
    """The issue's default number of visible tasks: 1.5 x the team, rounded up."""
    return math.ceil(1.5 * team)


PREFETCH_BUDGET = 20_000_000
"""Distinct task cells x map cells up to which all task distance tables are made before step 0."""


def run_lifelong(grid: Grid, starts: list[Cell], tasks: list[Cell], steps: int, assignment: str = 'fixed',
                 reveal: int | None = None, step_time_limit_s: float = 1.0, seed: int = 0,
                 clock: Callable[[], float] | None = None, core: str = 'native') -> LifelongResult:
    """Play ``steps`` steps of the lifelong instance (agents at ``starts``, errands ``tasks`` in order).

    Each step: the allocator completes and hands out tasks, :class:`LifelongPlanner` plans the step;
    if both together take longer than ``step_time_limit_s`` on ``clock`` (default wall-clock), every
    agent waits that step and it counts as a timeout. Completions at the final positions (step ``steps``)
    count. ``core``: the planner's (:class:`LifelongPlanner`). Raises :class:`LifelongInputError` for a
    bad instance or argument.
    """
    if not (isinstance(steps, int) and steps >= 1):
        raise LifelongInputError(f'steps: must be an integer >= 1, got {steps!r}')
    if not (step_time_limit_s > 0 and math.isfinite(step_time_limit_s)):
        raise LifelongInputError(f'step_time_limit_s: must be a finite number > 0 s, got {step_time_limit_s}')
    if not starts:
        raise LifelongInputError('agents: no agents')
    if not tasks:
        raise LifelongInputError('tasks: no tasks')
    reveal = default_reveal(len(starts)) if reveal is None else int(reveal)
    if reveal < 1:
        raise LifelongInputError(f'reveal: must be >= 1 visible task, got {reveal}')
    check_instance(grid, starts, tasks)
    with use_clock(clock):
        t0 = now()
        cache = DistanceCache(grid)
        planner = LifelongPlanner(grid, cache, seed=seed, core=core)
        distinct = list(dict.fromkeys(tasks))
        if len(distinct) * grid.width * grid.height <= PREFETCH_BUDGET:
            cache.prefetch(distinct)
            if core == 'native':
                planner.prefetch(distinct)
        try:
            allocator = make_allocator(assignment, grid, tasks, len(starts), reveal, cache)
        except ValueError as exc:
            raise LifelongInputError(str(exc)) from None
        preprocessing = now() - t0
        positions = list(starts)
        paths = [[p] for p in positions]
        times: list[float] = []
        timeouts = 0
        for step in range(steps):
            t = now()
            deadline = t + step_time_limit_s
            goals = allocator.update(step, positions)
            moves = planner.step(positions, goals, deadline)
            times.append(now() - t)
            if moves is None or times[-1] > step_time_limit_s:
                timeouts += 1
                moves = positions
            positions = moves
            for path, p in zip(paths, positions):
                path.append(p)
        allocator.complete(steps, positions)
    return LifelongResult(steps, allocator.rule.value, reveal, step_time_limit_s, paths, allocator.assignments,
                          times, timeouts, preprocessing, len(tasks))


def load_instance(map_path: str | Path, agents_path: str | Path, tasks_path: str | Path,
                  team: int) -> tuple[Grid, list[Cell], list[Cell]]:
    """Map, the first ``team`` start cells and the tasks of a League of Robot Runners instance."""
    from .grid import load_map

    try:
        grid = load_map(map_path)
    except MapFormatError as exc:
        raise LifelongInputError(str(exc)) from None
    starts = load_agents(agents_path, grid)
    if not (isinstance(team, int) and team >= 1):
        raise LifelongInputError(f'team: must be an integer >= 1, got {team!r}')
    if team > len(starts):
        raise LifelongInputError(f'team: {team} agents asked for, {agents_path} has {len(starts)}')
    tasks = load_tasks(tasks_path, grid)
    return grid, starts[:team], tasks
