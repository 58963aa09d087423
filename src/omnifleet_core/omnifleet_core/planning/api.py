"""The one entry point of fleet planning: :func:`plan_paths` (see the package docstring)."""
from __future__ import annotations

import math
from typing import Callable
from dataclasses import dataclass, field
from enum import Enum

from .clock import now, use_clock
from .distance import DistanceCache, connected_components, exact_heuristic_affordable
from .errors import PlanningError, Problem, check_request
from .grid import Cell, Grid
from .lns import improve_plan
from .native import load as load_native, plan_lacam_native
from .prioritized import plan_paper_prioritized
from .sipp import plan_prioritized_sipp


class Algorithm(str, Enum):
    """Multi-robot planners selectable in :func:`plan_paths`."""

    PAPER = 'paper'   # the seed report: one priority order, space-time A* (Manhattan)
    SIPP = 'sipp'     # prioritized planning with SIPP and priority restarts until the time limit
    LACAM = 'lacam'   # LaCAM* configuration search with PIBT, compiled core (complete, anytime)
    AUTO = 'auto'     # sipp for 70 % of the time limit, then lacam for the rest


DEFAULT_ALGORITHM = Algorithm.AUTO
AUTO_SIPP_SHARE = 0.7
"""Fraction of the time left after the distance tables that ``auto`` gives prioritized SIPP before
switching to LaCAM for the rest."""


@dataclass
class PlanResult:
    """The outcome of :func:`plan_paths`.

    Attributes:
        solved: True if ``paths`` is a complete conflict-free plan.
        algorithm: the algorithm's name (``Algorithm`` value).
        paths: per robot (same order as the request) its cells (col, row), one per timestep from t=0,
            waits included, ending with its arrival at the goal (it stays there afterwards). Empty
            when not solved.
        runtime_s: planning time [s] on the ``clock`` of the call (wall-clock by default), distance
            tables included.
        sum_of_costs: sum over robots of (len(path) - 1), i.e. each robot's final arrival time
            [timesteps]; 0 when not solved.
        makespan: the largest arrival time [timesteps]; 0 when not solved.
        message: why it was not solved (empty when solved).
        stats: algorithm details (e.g. ``restarts``, ``solved_by``).
    """

    solved: bool
    algorithm: str
    paths: list[list[Cell]] = field(default_factory=list)
    runtime_s: float = 0.0
    sum_of_costs: int = 0
    makespan: int = 0
    message: str = ''
    stats: dict = field(default_factory=dict)

    def to_json_dict(self) -> dict:
        """The JSON document of ``omnifleet plan`` (paths as lists of [x, y])."""
        return {
            'solved': self.solved,
            'algorithm': self.algorithm,
            'runtime_s': self.runtime_s,
            'sum_of_costs': self.sum_of_costs,
            'makespan': self.makespan,
            'paths': [[[int(c[0]), int(c[1])] for c in p] for p in self.paths],
            'message': self.message,
            'stats': self.stats,
        }


def trim_path(path: list[Cell], goal: Cell) -> list[Cell]:
    """Drop the trailing waits at the goal: the path then ends at the robot's final arrival."""
    end = len(path)
    while end > 1 and path[end - 2] == goal and path[end - 1] == goal:
        end -= 1
    return list(path[:end])


def plan_paths(grid: Grid, starts, goals, algorithm: str | Algorithm = DEFAULT_ALGORITHM,
               time_limit_s: float = 10.0, seed: int = 0, refine_time_s: float = 0.0,
               distance_cache: DistanceCache | None = None,
               clock: Callable[[], float] | None = None) -> PlanResult:
    """Plan conflict-free paths for robots from ``starts`` to ``goals`` (cells (col, row)) on ``grid``.

    Raises :class:`PlanningError` (naming the robot) for a start or goal outside the map or blocked,
    shared starts or goals, or a goal unreachable from its start. Running out of ``time_limit_s`` is not
    an error: the result has ``solved=False`` and a message.

    ``refine_time_s`` > 0: once a plan is found, spend up to that long (never past the time limit)
    lowering its sum of costs; the plan stays valid. A plan of the ``lacam`` algorithm is improved
    inside the compiled core (LaCAM* search and iterative refinement), any other plan by large
    neighbourhood search (:mod:`.lns`). ``stats['first_solution_s']`` is the time to the first plan.

    ``lacam`` and ``auto`` run LaCAM* in the compiled core (:mod:`.native`); a missing or stale build
    raises :class:`.native.NativeCoreError` before planning starts.

    ``distance_cache``: a :class:`DistanceCache` of this same grid kept by the caller between calls, so
    that the BFS tables of goals used before are not computed again (a fleet serving fixed stations).

    ``clock``: what the time limit and ``runtime_s`` are measured on, default wall-clock
    (``time.perf_counter``); ``time.process_time`` bounds this process's CPU time instead (used by the
    benchmark on the shared machine, where wall-clock depends on the other jobs).
    """
    with use_clock(clock):
        return _plan_paths(grid, starts, goals, algorithm, time_limit_s, seed, refine_time_s, distance_cache)


def _plan_paths(grid, starts, goals, algorithm, time_limit_s, seed, refine_time_s, distance_cache) -> PlanResult:
    t0 = now()
    try:
        algo = Algorithm(algorithm)
    except ValueError:
        names = ', '.join(a.value for a in Algorithm)
        raise PlanningError(Problem.BAD_REQUEST, None,
                            f'algorithm {algorithm!r} unknown; choose one of {names}') from None
    if not (refine_time_s >= 0 and math.isfinite(refine_time_s)):
        raise PlanningError(Problem.BAD_REQUEST, None, f'refine_time_s must be >= 0 s, got {refine_time_s}')
    if not (time_limit_s > 0 and math.isfinite(time_limit_s)):
        raise PlanningError(Problem.BAD_REQUEST, None,
                            f'time_limit_s must be a finite number > 0 s, got {time_limit_s}')
    starts, goals = check_request(grid, starts, goals, components=connected_components(grid))
    deadline = t0 + float(time_limit_s)
    stats: dict = {}
    if distance_cache is not None and distance_cache.grid is not grid:
        raise PlanningError(Problem.BAD_REQUEST, None, 'distance_cache was made for another grid object')
    cache = distance_cache if distance_cache is not None else DistanceCache(grid)
    if algo in (Algorithm.LACAM, Algorithm.AUTO):
        load_native()
    refined_inside = False
    if algo is Algorithm.PAPER:
        paths = plan_paper_prioritized(grid, starts, goals, deadline, stats=stats)
    elif algo is Algorithm.SIPP:
        paths = plan_prioritized_sipp(grid, starts, goals, deadline, cache=cache, seed=seed, stats=stats)
    elif algo is Algorithm.LACAM:
        t_lacam = now()
        paths = plan_lacam_native(grid, starts, goals, deadline, refine_time_s, seed=seed, stats=stats)
        refined_inside = paths is not None and refine_time_s > 0
        if refined_inside:
            stats['first_solution_s'] = t_lacam - t0 + stats['lacam_first_solution_s']
            stats['first_sum_of_costs'] = stats['lacam_first_sum_of_costs']
    else:
        if exact_heuristic_affordable(grid, len(starts)):
            cache.prefetch(goals, deadline)  # both stages use the distance tables: they do not count in the split
        first = now() + AUTO_SIPP_SHARE * max(0.0, deadline - now())
        paths = plan_prioritized_sipp(grid, starts, goals, first, cache=cache, seed=seed, stats=stats)
        stats['solved_by'] = 'sipp'
        if paths is None:
            paths = plan_lacam_native(grid, starts, goals, deadline, seed=seed, stats=stats)
            stats['solved_by'] = 'lacam' if paths is not None else None
    runtime = now() - t0
    if paths is None:
        if stats.get('lacam_exhausted'):
            why = 'no plan exists: LaCAM searched every reachable configuration of the robots'
        elif now() >= deadline:
            why = f'no plan found within the time limit of {time_limit_s:g} s'
        else:
            why = 'the planner found no plan (prioritized planning is incomplete)'

        if 'failed_robot' in stats:
            why += f'; robot {stats["failed_robot"]} could not be planned'
        return PlanResult(False, algo.value, runtime_s=runtime, message=why, stats=stats)
    paths = [trim_path(p, g) for p, g in zip(paths, goals)]
    stats.setdefault('first_solution_s', runtime)
    if refine_time_s > 0 and not refined_inside:
        before = sum(len(p) - 1 for p in paths)
        paths = improve_plan(grid, starts, goals, paths, min(deadline, now() + refine_time_s),
                             cache=cache, seed=seed, stats=stats)
        stats['first_sum_of_costs'] = before
        runtime = now() - t0
    costs = [len(p) - 1 for p in paths]
    return PlanResult(True, algo.value, paths, runtime, sum(costs), max(costs), '', stats)
