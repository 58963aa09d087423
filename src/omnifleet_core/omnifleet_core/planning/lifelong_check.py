"""An independent checker of lifelong runs (the JSON of ``omnifleet lifelong``), written apart from the
lifelong planner and the allocators: it shares only the grid's ``blocked`` array.

Rules checked (League of Robot Runners 2023, 4-connected, see ``omnifleet lifelong --help``):

- paths: one per agent, ``steps + 1`` cells ``[x, y]`` (x the column), starting at the agent's start;
  every cell on the map and free; each step a wait or a move to a 4-neighbour; no two agents in one cell
  at a step (vertex conflict); no two agents exchanging cells in one step (swap conflict);
- assignments: task and agent indices valid, each task committed at most once, an agent holds at most one
  task at a time and gets at most one new task per step; a completed task's agent stands on the task's
  cell at ``completed_step`` and not at any step from ``assigned_step`` to ``completed_step - 1`` (a task
  is done the first time its agent stands on it); a task not completed was never stood on by its agent
  after it was assigned (up to ``steps``); ``tasks_completed`` and ``throughput`` match;
- ``fixed``: agent i starts with task i at step 0; tasks are committed in file order (by step, then
  agent); an agent without a task gets the next one at the step it completes its task (the step after,
  if it completed it at the very step it got it) while tasks remain;
- ``free``: a task committed at step s was among the first ``reveal`` tasks (file order) not committed
  before step s;
- rule None: no allocation rule is checked (e.g. the benchmark's one-batch-at-a-time baseline).
"""
from __future__ import annotations

import bisect


def lifelong_violations(blocked, starts, tasks, doc: dict, rule: str, reveal: int,
                        limit: int = 20) -> list[str]:
    """Human-readable violations (empty if the run is valid), at most ``limit``.

    ``blocked``: bool array ``[row, col]``; ``starts``: the team's start cells ``(x, y)``; ``tasks``: all
    task cells ``(x, y)`` in file order; ``doc``: the run's JSON document; ``rule``: 'fixed', 'free' or None.
    """
    out: list[str] = []

    class _Full(Exception):
        pass

    def bad(msg: str) -> None:
        out.append(msg)
        if len(out) >= limit:
            raise _Full

    try:
        _check(blocked, [tuple(s) for s in starts], [tuple(t) for t in tasks], doc, rule, reveal, bad)
    except _Full:
        pass
    return out


def _check(blocked, starts, tasks, doc, rule, reveal, bad) -> None:
    rows, cols = len(blocked), len(blocked[0])
    steps = doc.get('steps')
    paths = doc.get('paths')
    if not isinstance(steps, int) or steps < 1:
        bad(f'steps: {steps!r} is not a positive integer')
        return
    if not isinstance(paths, list) or len(paths) != len(starts):
        bad(f'paths: expected {len(starts)} agents, got {len(paths) if isinstance(paths, list) else paths!r}')
        return
    cells: list[list[tuple[int, int]]] = []
    for i, path in enumerate(paths):
        if len(path) != steps + 1:
            bad(f'agent {i}: path has {len(path)} cells, expected steps + 1 = {steps + 1}')
            return
        p = [(int(c[0]), int(c[1])) for c in path]
        cells.append(p)
        if p[0] != starts[i]:
            bad(f'agent {i}: path starts at {p[0]}, its start is {starts[i]}')
        for t, (x, y) in enumerate(p):
            if not (0 <= x < cols and 0 <= y < rows):
                bad(f'agent {i}: step {t}: cell {(x, y)} is off the {cols} x {rows} map')
            elif blocked[y][x]:
                bad(f'agent {i}: step {t}: cell {(x, y)} is blocked')
            if t and abs(x - p[t - 1][0]) + abs(y - p[t - 1][1]) > 1:
                bad(f'agent {i}: step {t - 1}->{t}: {p[t - 1]} -> {(x, y)} is not a wait or a 4-connected move')
    n = len(cells)
    for t in range(steps + 1):
        at: dict = {}
        for i in range(n):
            c = cells[i][t]
            if c in at:
                bad(f'vertex conflict: agents {at[c]} and {i} both at {c} at step {t}')
            at[c] = i
        if t == 0:
            continue
        for i in range(n):
            a, b = cells[i][t - 1], cells[i][t]
            if a == b:
                continue
            j = at.get(a)
            if j is not None and j != i and cells[j][t - 1] == b and i < j:
                bad(f'swap conflict: agents {i} and {j} exchange {a} and {b} at step {t - 1}->{t}')
    _check_assignments(starts, tasks, doc, rule, reveal, cells, steps, bad)


def _check_assignments(starts, tasks, doc, rule, reveal, cells, steps, bad) -> None:
    n = len(starts)
    entries = doc.get('assignments')
    if not isinstance(entries, list):
        bad('assignments: missing or not a list')
        return
    seen_task: set = set()
    per_agent: dict[int, list[dict]] = {i: [] for i in range(n)}
    done = 0
    for e in entries:
        task, agent, s, c = e.get('task'), e.get('agent'), e.get('assigned_step'), e.get('completed_step')
        if not (isinstance(task, int) and 0 <= task < len(tasks)):
            bad(f'assignment {e}: task index out of range 0..{len(tasks) - 1}')
            continue
        if not (isinstance(agent, int) and 0 <= agent < n):
            bad(f'assignment {e}: agent index out of range 0..{n - 1}')
            continue
        if not (isinstance(s, int) and 0 <= s <= steps):
            bad(f'task {task}: assigned_step {s!r} outside 0..{steps}')
            continue
        if task in seen_task:
            bad(f'task {task}: committed more than once')
        seen_task.add(task)
        goal = tasks[task]
        path = cells[agent]
        if c is not None:
            if not (isinstance(c, int) and s <= c <= steps):
                bad(f'task {task}: completed_step {c!r} outside {s}..{steps}')
                continue
            done += 1
            if path[c] != goal:
                bad(f'task {task}: agent {agent} is at {path[c]} at completed_step {c}, the task is at {goal}')
            first = next((t for t in range(s, c) if path[t] == goal), None)
            if first is not None:
                bad(f'task {task}: agent {agent} stood on it at step {first}, before completed_step {c}')
        else:
            first = next((t for t in range(s, steps + 1) if path[t] == goal), None)
            if first is not None:
                bad(f'task {task}: agent {agent} stood on it at step {first} but it is not completed')
        per_agent[agent].append(e)
    if doc.get('tasks_completed') != done:
        bad(f'tasks_completed: {doc.get("tasks_completed")!r}, but {done} assignments are completed')
    throughput = doc.get('throughput')
    if not isinstance(throughput, (int, float)) or abs(throughput - done / steps) > 1e-9:
        bad(f'throughput: {throughput!r}, expected tasks_completed / steps = {done / steps}')
    # one task at a time, at most one new task per step
    for agent, mine in per_agent.items():
        mine.sort(key=lambda e: e['assigned_step'])
        free_from = 0
        for k, e in enumerate(mine):
            if free_from is None or e['assigned_step'] < free_from:
                bad(f'agent {agent}: task {e["task"]} assigned at step {e["assigned_step"]} while it held '
                    f'task {mine[k - 1]["task"]} (free from step {free_from})')
            c = e['completed_step']
            free_from = None if c is None else max(c, e['assigned_step'] + 1)
    if rule == 'fixed':
        _check_fixed(n, tasks, entries, per_agent, steps, bad)
    elif rule == 'free':
        _check_free(tasks, entries, reveal, bad)
    elif rule is not None:
        bad(f'rule {rule!r}: unknown (fixed, free, or None for no allocation rule)')


def _check_fixed(n, tasks, entries, per_agent, steps, bad) -> None:
    for i in range(min(n, len(tasks))):
        first = per_agent[i][0] if per_agent[i] else None
        if first is None or first['task'] != i or first['assigned_step'] != 0:
            bad(f'fixed: agent {i} must start with task {i} at step 0, got {first}')
    order = sorted(entries, key=lambda e: (e['assigned_step'], e['agent']))
    for k, e in enumerate(order):
        if e['task'] != k:
            bad(f'fixed: the {k}-th committed task (step {e["assigned_step"]}, agent {e["agent"]}) is task '
                f'{e["task"]}, expected task {k} (file order)')
            break
    if len(order) < len(tasks):  # tasks remained: no agent may have been left without one
        for agent, mine in per_agent.items():
            if not mine:
                continue
            last = mine[-1]
            c = last['completed_step']
            if c is None:
                continue
            free_at = max(c, last['assigned_step'] + 1)
            if free_at <= steps - 1:
                bad(f'fixed: agent {agent} was free from step {free_at} with tasks left but got none')


def _check_free(tasks, entries, reveal, bad) -> None:
    by_step: dict[int, list[int]] = {}
    for e in entries:
        by_step.setdefault(e['assigned_step'], []).append(e['task'])
    remaining = list(range(len(tasks)))  # not committed before the step looked at, in file order
    for s in sorted(by_step):
        chosen = by_step[s]
        for t in chosen:
            k = bisect.bisect_left(remaining, t)
            if not (k < len(remaining) and remaining[k] == t and k < reveal):
                bad(f'free: task {t} committed at step {s} was not among the {reveal} visible tasks '
                    f'(the first uncommitted ones were {remaining[:3]}...)')
        for t in chosen:
            k = bisect.bisect_left(remaining, t)
            if k < len(remaining) and remaining[k] == t:
                del remaining[k]


class InvalidLifelongRun(ValueError):
    """A lifelong run that breaks the rules; the message lists the violations."""


def check_lifelong(blocked, starts, tasks, doc: dict, rule: str, reveal: int) -> None:
    """Raise :class:`InvalidLifelongRun` listing the violations if the run is not valid."""
    problems = lifelong_violations(blocked, starts, tasks, doc, rule, reveal)
    if problems:
        raise InvalidLifelongRun('invalid lifelong run:\n  ' + '\n  '.join(problems))
