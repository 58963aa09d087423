"""Lifelong MAPF benchmark: throughput and planning time per step on the League of Robot Runners 2023
instance warehouse_small, ``fixed`` and ``free`` assignment, next to a one-batch-at-a-time baseline.

Data: ``../shared/data/lifelong/`` relative to the repository root (see its README). Per team size N:

- ``fixed`` / ``free``: :func:`omnifleet_core.planning.lifelong.run_lifelong` (one-step PIBT, the step
  time limit applied on the benchmark's clock, a late step makes every agent wait);
- ``batch``: every agent gets a task (file order), all are planned at once with the one-shot planner
  :func:`omnifleet_core.planning.plan_paths` (``lacam``, the compiled core: complete, and the fastest
  one-shot planner here at 200 agents; ``--batch-algorithm``), the agents follow the plan until all are done,
  then the next batch. plan_paths needs distinct goals, so a task whose cell repeats one already in the
  batch waits for the next batch (first in line), and an agent already standing on a task's cell takes
  that task. Planning time
  costs steps as in the lifelong rule: every full step time limit spent planning is one step everyone
  waits.

Every run's document passes the independent validator (:mod:`omnifleet_core.planning.lifelong_check`;
the batch baseline without an allocation rule). Results go to bench/RESULTS.md, section ``lifelong``,
rewritten after every run (an interrupted run leaves what it measured).

``free`` against ``fixed`` is judged over the same steps: the tasks each completed by the step at which
the first of the two ran out of the file's tasks (all steps if neither did). On warehouse_small the
file's 20000 tasks fall on 382 cells, and ``free`` at 100 and 200 agents hands them all out within a
few hundred steps; its throughput over 5000 steps is then the file's size, not the planner's rate.

    python3 bench/lifelong.py                      # full run: N = 50, 100, 200, 5000 steps
    python3 bench/lifelong.py --quick              # N = 50, 300 steps, no RESULTS.md update
"""
from __future__ import annotations

import argparse
import bisect
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
sys.path.insert(0, str(ROOT / 'src' / 'omnifleet_core'))

from omnifleet_core.planning import DistanceCache, plan_paths  # noqa: E402
from omnifleet_core.planning.lifelong import load_instance, run_lifelong  # noqa: E402
from omnifleet_core.planning.distance import load_compiled  # noqa: E402
from omnifleet_core.planning.lifelong_check import check_lifelong  # noqa: E402

load_compiled()          # the compiled core, loaded before the first timed plan

DATA_REL = Path('..') / 'shared' / 'data' / 'lifelong'
CLOCKS = {'cpu': time.process_time, 'wall': time.perf_counter}
MODES = ('fixed', 'free', 'batch')


@dataclass
class Run:
    team: int
    mode: str
    steps: int
    tasks_completed: int
    throughput: float
    times_s: dict           # p50, p99, max of the per-step (batch: per-plan) planning time
    timeouts: int
    tasks_out_step: int | None   # step at which the last task of the file was handed out (None: never)
    wall_s: float
    extra: dict = field(default_factory=dict)

    def completed_by(self, step: int) -> int:
        """Tasks completed at or before ``step``."""
        return bisect.bisect_right(self.extra['completed_steps'], step)

    @property
    def rate_while_tasks_last(self) -> float:
        """Tasks completed per step over the steps before the task file ran out (all steps if never)."""
        horizon = self.tasks_out_step if self.tasks_out_step is not None else self.steps
        return self.extra.get('completed_by_out', self.tasks_completed) / max(1, horizon)


def percentiles(values: list[float]) -> dict:
    v = sorted(values)
    if not v:
        return {'p50': 0.0, 'p99': 0.0, 'max': 0.0}
    return {'p50': statistics.median(v), 'p99': v[min(len(v) - 1, -(-99 * len(v) // 100) - 1)], 'max': v[-1]}


def run_batches(grid, starts, tasks, steps: int, step_time_limit_s: float, clock, batch_time_limit_s: float,
                algorithm: str,
                log=print) -> dict:
    """The one-batch-at-a-time baseline (see the module docstring); returns a lifelong JSON document."""
    n = len(starts)
    positions = list(starts)
    paths = [[p] for p in positions]
    assignments: list[dict] = []
    plan_times: list[float] = []
    pending = list(range(len(tasks)))  # tasks not handed out yet, in file order
    waited = 0
    failures = 0
    cache = DistanceCache(grid)
    t = 0
    while t < steps and pending:
        free = list(range(n))
        at = {p: i for i, p in enumerate(positions)}
        used: set = set()
        chosen: dict[int, int] = {}  # agent -> task
        scanned = 0
        while scanned < len(pending) and free:
            task = pending[scanned]
            scanned += 1
            cell = tasks[task]
            if cell in used:
                continue  # stays pending, first in line for the next batch
            j = at.get(cell)
            agent = j if j is not None and j in free else free[0]
            free.remove(agent)
            chosen[agent] = task
            used.add(cell)
        taken = set(chosen.values())
        pending = [k for k in pending[:scanned] if k not in taken] + pending[scanned:]
        goals = [tasks[chosen[i]] if i in chosen else positions[i] for i in range(n)]
        seed = 0
        while True:
            res = plan_paths(grid, positions, goals, algorithm=algorithm, time_limit_s=batch_time_limit_s,
                             seed=seed, distance_cache=cache, clock=clock)
            plan_times.append(res.runtime_s)
            lost = int(res.runtime_s // step_time_limit_s)  # full step limits spent: everyone waits
            for path, p in zip(paths, positions):
                path.extend([p] * min(lost, steps - t))
            waited += min(lost, steps - t)
            t = min(steps, t + lost)
            if res.solved or t >= steps:
                break
            failures += 1
            seed += 1
        if not res.solved:
            break
        for agent, task in chosen.items():
            assignments.append({'task': task, 'agent': agent, 'assigned_step': t, 'completed_step': None})
        length = max(len(p) for p in res.paths)
        span = min(length - 1, steps - t)
        for i, p in enumerate(res.paths):
            padded = p + [p[-1]] * (length - len(p))
            paths[i].extend(padded[1:span + 1])
        for a in assignments[-len(chosen):]:
            path = paths[a['agent']]
            goal = tasks[a['task']]
            a['completed_step'] = next((s for s in range(t, t + span + 1) if path[s] == goal), None)
        if span == 0 and t < steps:  # every task of the batch was where its agent stood: one step passes
            for path in paths:
                path.append(path[-1])
            span = 1
        t += span
        positions = [p[-1] for p in paths]
        log(f'  batch: {len(chosen)} tasks, plan {res.runtime_s:.3f} s, makespan {length - 1}, step {t}')
    for path in paths:
        path.extend([path[-1]] * (steps + 1 - len(path)))
    done = sum(1 for a in assignments if a['completed_step'] is not None)
    return {'tasks_completed': done, 'steps': steps, 'throughput': done / steps,
            'planning_time_s': percentiles(plan_times), 'timeouts': waited, 'plan_failures': failures,
            'batches': len(plan_times), 'tasks_total': len(tasks),
            'paths': [[[int(c[0]), int(c[1])] for c in p] for p in paths], 'assignments': assignments}


def one_run(data: Path, team: int, mode: str, args) -> Run:
    grid, starts, tasks = load_instance(data / 'warehouse_small.map', data / f'warehouse_small_{team}.agents',
                                        data / 'warehouse_small.tasks', team)
    clock = CLOCKS[args.clock]
    wall0 = time.perf_counter()
    if mode == 'batch':
        doc = run_batches(grid, starts, tasks, args.steps, args.step_time_limit, clock, args.batch_time_limit,
                          args.batch_algorithm,
                          log=(lambda *_a: None) if not args.verbose else print)
        reveal, rule = 0, None
    else:
        result = run_lifelong(grid, starts, tasks, args.steps, mode, step_time_limit_s=args.step_time_limit,
                              clock=clock)
        doc = result.to_json_dict()
        reveal, rule = result.reveal, mode
    wall = time.perf_counter() - wall0
    check_lifelong(grid.blocked, starts, tasks, doc, rule, reveal)
    assigned = {a['task']: a for a in doc['assignments']}
    out = assigned[len(tasks) - 1]['assigned_step'] if len(assigned) == len(tasks) else None
    extra = {'validated': True, 'completed_steps': sorted(a['completed_step'] for a in doc['assignments']
                                                          if a['completed_step'] is not None)}
    if out is not None:
        extra['completed_by_out'] = sum(1 for a in doc['assignments']
                                        if a['completed_step'] is not None and a['completed_step'] <= out)
    if mode == 'batch':
        extra.update(batches=doc['batches'], plan_failures=doc['plan_failures'])
    return Run(team, mode, args.steps, doc['tasks_completed'], doc['throughput'], doc['planning_time_s'],
               doc['timeouts'], out, wall, extra)


def table(runs: list[Run], clock: str) -> str:
    lines = [f'| N | mode | tasks done | throughput [tasks/step] | tasks/step while tasks last | '
             f'planning per step p50 / p99 / max [{clock} ms] | timeouts (steps all waited) | '
             f'task file ran out at step | wall [s] |',
             '| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |']
    for r in runs:
        t = r.times_s
        what = ('per batch plan: ' if r.mode == 'batch' else '') + \
            f'{t["p50"] * 1e3:.2f} / {t["p99"] * 1e3:.2f} / {t["max"] * 1e3:.2f}'
        mode = r.mode if r.mode != 'batch' else f'batch ({r.extra["batches"]} plans)'
        lines.append(f'| {r.team} | {mode} | {r.tasks_completed} | {r.throughput:.3f} | '
                     f'{r.rate_while_tasks_last:.3f} | {what} | {r.timeouts} | '
                     f'{r.tasks_out_step if r.tasks_out_step is not None else "-"} | {r.wall_s:.0f} |')
    return '\n'.join(lines)


def goals(runs: list[Run], limit_s: float) -> str:
    by = {(r.team, r.mode): r for r in runs}
    out = []
    for r in runs:
        if r.mode == 'fixed' or r.mode == 'free':
            if r.team == 200:
                out.append(f'- no timeout at 200 agents with a {limit_s:g} s step limit ({r.mode}): '
                           f'{r.timeouts} timeouts, worst step {r.times_s["max"] * 1e3:.1f} ms: '
                           f'**{"met" if r.timeouts == 0 else "NOT met"}**')
    for team in sorted({r.team for r in runs}):
        fixed, free = by.get((team, 'fixed')), by.get((team, 'free'))
        if fixed and free:
            window = min(r.tasks_out_step if r.tasks_out_step is not None else r.steps for r in (fixed, free))
            a, b = free.completed_by(window), fixed.completed_by(window)
            ratio = a / b if b else float('inf')
            whole = free.throughput / fixed.throughput if fixed.throughput else float('inf')
            out.append(f'- free >= 1.1 x fixed, N = {team}: over steps 0-{window} (until the first of the two '
                       f'ran out of tasks) free completed {a} tasks, fixed {b}: ratio {ratio:.2f} '
                       f'(over all {fixed.steps} steps {whole:.2f}): **{"met" if ratio >= 1.1 else "NOT met"}**')
    return '\n'.join(out)


def write(args, runs: list[Run], elapsed: float, load_before: tuple, complete: bool) -> None:
    from _results import write_section

    cmd = 'python3 bench/lifelong.py' + ''.join(
        f' {flag} {value}' for flag, value, default in (
            ('--steps', args.steps, 5000), ('--step-time-limit', args.step_time_limit, 1.0),
            ('--clock', args.clock, 'cpu'), ('--jobs', args.jobs, 1),
            ('--batch-algorithm', args.batch_algorithm, 'lacam')) if value != default)
    status = '' if complete else '**Partial run** (interrupted or still running): the rows so far.\n\n'
    load_now = os.getloadavg()
    text = (f'## lifelong: lifelong MAPF on warehouse_small (League of Robot Runners 2023 instance)\n\n{status}'
            f'Command: `. scripts/env.sh && {cmd}` (data `{DATA_REL}/` from the repository root; '
            f'one run is `scripts/omnifleet lifelong --map warehouse_small.map --agents '
            f'warehouse_small_N.agents --tasks warehouse_small.tasks --team N --steps {args.steps} '
            f'--assignment fixed|free --json OUT`). {args.steps} steps, step time limit '
            f'{args.step_time_limit:g} s on the {args.clock} clock (this process\'s CPU seconds for cpu: '
            f'the machine is shared, and wall-clock would measure the other jobs); a step\'s time is the '
            f'allocation plus the PIBT step. fixed = the 2023 rule (agent i starts with task i, a '
            f'finishing agent takes the next task in file order); free = optimal matching of all agents to '
            f'the next 1.5 N tasks by distance from where each agent will be free; batch = all agents get '
            f'a task, plan_paths ({args.batch_algorithm}, {args.batch_time_limit:g} s limit) plans them at once, wait until '
            f'all are done, repeat (its timeouts = steps waited while planning, one per full step limit '
            f'spent). "tasks/step while tasks last" divides the tasks completed by then by the step at '
            f'which the last of the file\'s 20000 tasks was handed out, when that happened (the file\'s tasks fall '
            f'on 382 cells: free hands them out fast); free is judged against fixed over the same steps, '
            f'the tasks each completed until the first of the two ran out. Every run '
            f'passed the independent validator (lifelong_check). Ran {elapsed:.0f} s wall on '
            f'{platform.machine()} with {os.cpu_count()} cores, load average (1/5/15 min) '
            f'{load_before[0]:.1f}/{load_before[1]:.1f}/{load_before[2]:.1f} at the start and '
            f'{load_now[0]:.1f}/{load_now[1]:.1f}/{load_now[2]:.1f} at the end (shared machine: wall '
            f'times are inflated by the other jobs).\n\n'
            f'{table(runs, args.clock)}\n\nGoals (issue 13):\n\n{goals(runs, args.step_time_limit)}\n')
    write_section('lifelong', text)
    print('wrote bench/RESULTS.md section lifelong' + ('' if complete else ' (partial)'), flush=True)


def _job(item):
    data, team, mode, args = item
    return one_run(data, team, mode, args)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='N = 50, 300 steps, print only')
    parser.add_argument('--teams', type=int, nargs='+', default=[50, 100, 200])
    parser.add_argument('--modes', nargs='+', choices=MODES, default=list(MODES))
    parser.add_argument('--steps', type=int, default=5000)
    parser.add_argument('--step-time-limit', type=float, default=1.0, help='[s] per step')
    parser.add_argument('--batch-time-limit', type=float, default=30.0,
                        help='[s] plan_paths time limit of one batch of the baseline (default 30)')
    parser.add_argument('--batch-algorithm', default='lacam',
                        help='plan_paths algorithm of the batch baseline (default lacam)')
    parser.add_argument('--clock', choices=sorted(CLOCKS), default='cpu')
    parser.add_argument('--jobs', type=int, default=1, help='runs in parallel (default 1)')
    parser.add_argument('--verbose', action='store_true')
    parser.add_argument('--data', type=Path, default=ROOT / DATA_REL)
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f'lifelong benchmark: data directory {args.data} not found (expected {DATA_REL} from the repo root)',
              file=sys.stderr)
        return 2
    if args.quick:
        args.teams, args.steps = [50], 300
    items = [(args.data, team, mode, args) for mode in args.modes for team in args.teams]
    t0 = time.perf_counter()
    load_before = os.getloadavg()
    runs: list[Run] = []

    def done(run: Run) -> None:
        runs.append(run)
        runs.sort(key=lambda r: (r.team, MODES.index(r.mode)))
        print(f'N={run.team:4d} {run.mode:6s} tasks {run.tasks_completed:6d} throughput {run.throughput:.3f} '
              f'p50 {run.times_s["p50"] * 1e3:.2f} ms max {run.times_s["max"] * 1e3:.2f} ms '
              f'timeouts {run.timeouts} wall {run.wall_s:.0f} s', flush=True)
        if not args.quick:
            write(args, runs, time.perf_counter() - t0, load_before, complete=len(runs) == len(items))

    if args.jobs > 1:
        from multiprocessing import Pool
        with Pool(args.jobs) as pool:
            for run in pool.imap_unordered(_job, items):
                done(run)
    else:
        for item in items:
            done(_job(item))
    print(table(runs, args.clock))
    print(goals(runs, args.step_time_limit))
    return 0


if __name__ == '__main__':
    sys.exit(main())
