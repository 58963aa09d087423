"""Errors of the fleet planners: each names the robot (index into the starts/goals lists) and the problem."""
from __future__ import annotations

from enum import Enum

from .grid import Cell, Grid


class Problem(str, Enum):
    """What is wrong with a planning request."""

    START_OUTSIDE_MAP = 'start outside the map'
    GOAL_OUTSIDE_MAP = 'goal outside the map'
    START_ON_OBSTACLE = 'start on an obstacle'
    GOAL_ON_OBSTACLE = 'goal on an obstacle'
    DUPLICATE_START = 'start shared with another robot'
    DUPLICATE_GOAL = 'goal shared with another robot'
    GOAL_UNREACHABLE = 'goal unreachable from the start'
    BAD_REQUEST = 'bad request'


class PlanningError(ValueError):
    """A request the planners cannot accept; ``robot`` is the index of the robot at fault (or None)."""

    def __init__(self, problem: Problem, robot: int | None, detail: str):
        self.problem = problem
        self.robot = robot
        self.detail = detail
        who = f'robot {robot}: ' if robot is not None else ''
        super().__init__(f'{who}{problem.value}: {detail}')


def _as_cell(value, what: str, robot: int) -> Cell:
    try:
        col, row = value
        if int(col) != col or int(row) != row:
            raise ValueError
        return (int(col), int(row))
    except (TypeError, ValueError):
        raise PlanningError(Problem.BAD_REQUEST, robot, f'{what} must be a cell (col, row) of integers, '
                            f'got {value!r}') from None


def check_request(grid: Grid, starts, goals, components: list[int] | None = None
                  ) -> tuple[list[Cell], list[Cell]]:
    """Validate a planning request and return the starts and goals as lists of integer cells.

    Raises :class:`PlanningError` for the first problem found (in robot order): a start or goal outside
    the map or on an obstacle, two robots sharing a start or a goal, a goal in another connected part of
    the map than the start (``components`` from :func:`distance.connected_components`).
    """
    starts, goals = list(starts), list(goals)
    if len(starts) != len(goals):
        raise PlanningError(Problem.BAD_REQUEST, None,
                            f'{len(starts)} starts but {len(goals)} goals; give one of each per robot')
    if not starts:
        raise PlanningError(Problem.BAD_REQUEST, None, 'no robots to plan')
    starts = [_as_cell(s, 'start', i) for i, s in enumerate(starts)]
    goals = [_as_cell(g, 'goal', i) for i, g in enumerate(goals)]
    size = f'{grid.width} x {grid.height} cells'
    seen_start: dict[Cell, int] = {}
    seen_goal: dict[Cell, int] = {}
    for i, (s, g) in enumerate(zip(starts, goals)):
        if not grid.in_bounds(s):
            raise PlanningError(Problem.START_OUTSIDE_MAP, i, f'start {s} is outside the {size} map')
        if not grid.in_bounds(g):
            raise PlanningError(Problem.GOAL_OUTSIDE_MAP, i, f'goal {g} is outside the {size} map')
        if grid.blocked[s[1], s[0]]:
            raise PlanningError(Problem.START_ON_OBSTACLE, i, f'start {s} is a blocked cell')
        if grid.blocked[g[1], g[0]]:
            raise PlanningError(Problem.GOAL_ON_OBSTACLE, i, f'goal {g} is a blocked cell')
        if s in seen_start:
            raise PlanningError(Problem.DUPLICATE_START, i, f'start {s} is also robot {seen_start[s]}\'s start')
        if g in seen_goal:
            raise PlanningError(Problem.DUPLICATE_GOAL, i, f'goal {g} is also robot {seen_goal[g]}\'s goal')
        seen_start[s] = i
        seen_goal[g] = i
        if components is not None and components[grid.index(s)] != components[grid.index(g)]:
            raise PlanningError(Problem.GOAL_UNREACHABLE, i,
                                f'no 4-connected path from start {s} to goal {g} on the map')
    return starts, goals
