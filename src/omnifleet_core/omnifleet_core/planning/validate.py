"""An independent checker of multi-robot plans (written apart from the planners; shares only the grid).

Rules (MovingAI MAPF): robot i's path starts at its start and ends at its goal; every step stays in the
map on a free cell and either waits or moves to a 4-connected neighbour; after its last step a robot
stays at its goal for ever; no two robots are in one cell at one timestep (vertex conflict) and no two
robots exchange cells in one step (swap conflict).
"""
from __future__ import annotations

from .grid import Grid


def plan_violations(grid: Grid, starts, goals, paths, limit: int = 20) -> list[str]:
    """Human-readable violations of the rules above (empty if the plan is valid), at most ``limit``."""
    out: list[str] = []

    def report(msg: str) -> bool:
        out.append(msg)
        return len(out) >= limit

    if not (len(starts) == len(goals) == len(paths)):
        return [f'{len(starts)} starts, {len(goals)} goals and {len(paths)} paths: counts differ']
    rows, cols = grid.blocked.shape
    norm = []
    for i, path in enumerate(paths):
        cells = [(int(p[0]), int(p[1])) for p in path]
        norm.append(cells)
        if not cells:
            if report(f'robot {i}: empty path'):
                return out
            continue
        if cells[0] != tuple(starts[i]):
            if report(f'robot {i}: path starts at {cells[0]}, its start is {tuple(starts[i])}'):
                return out
        if cells[-1] != tuple(goals[i]):
            if report(f'robot {i}: path ends at {cells[-1]}, its goal is {tuple(goals[i])}'):
                return out
        for t, (x, y) in enumerate(cells):
            if not (0 <= x < cols and 0 <= y < rows):
                if report(f'robot {i}: t={t}: cell {(x, y)} outside the {cols} x {rows} map'):
                    return out
            elif grid.blocked[y, x]:
                if report(f'robot {i}: t={t}: cell {(x, y)} is an obstacle'):
                    return out
            if t > 0:
                px, py = cells[t - 1]
                if abs(px - x) + abs(py - y) > 1:
                    if report(f'robot {i}: t={t - 1}->{t}: jump {(px, py)} -> {(x, y)} is not a 4-connected move'):
                        return out
    horizon = max((len(c) for c in norm), default=0)

    def where(i: int, t: int):
        cells = norm[i]
        if not cells:
            return None
        return cells[t] if t < len(cells) else cells[-1]

    for t in range(horizon):
        seen: dict[tuple[int, int], int] = {}
        for i in range(len(norm)):
            c = where(i, t)
            if c is None:
                continue
            if c in seen:
                if report(f'vertex conflict: robots {seen[c]} and {i} both at {c} at t={t}'):
                    return out
            else:
                seen[c] = i
        if t == 0:
            continue
        moves: dict[tuple, int] = {}
        for i in range(len(norm)):
            a, b = where(i, t - 1), where(i, t)
            if a is None or a == b:
                continue
            moves[(a, b)] = i
        for (a, b), i in moves.items():
            j = moves.get((b, a))
            if j is not None and i < j:
                if report(f'swap conflict: robots {i} and {j} exchange {a} and {b} at t={t - 1}->{t}'):
                    return out
    return out


class InvalidPlan(ValueError):
    """A plan that breaks the rules; the message lists the violations."""


def check_plan(grid: Grid, starts, goals, paths) -> None:
    """Raise :class:`InvalidPlan` listing the violations if the plan is not valid."""
    problems = plan_violations(grid, starts, goals, paths)
    if problems:
        raise InvalidPlan('invalid plan:\n  ' + '\n  '.join(problems))
