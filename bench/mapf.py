"""MAPF benchmark: LaCAM* of the compiled core on the acceptance instances of issue 16, and the paper's
prioritized planner against ours on MovingAI maps, for growing N.

Part ``lacam`` (section ``mapf_lacam``): warehouse-10-20-10-2-1 (generated-1..3) with 100-800 agents,
random-32-32-10 with 100-400, warehouse-20-40-10-2-2 (1..3) with 500-2000; ``plan_paths(...,
algorithm='lacam', refine_time_s=limit)`` (LaCAM* search and refinement until the time limit); solved
count, time to the first plan, sum of costs / LB of the first plan and at the limit, beside LaCAM3's
figures quoted from issue 16.

Part ``comparison`` (section ``mapf``) -- data: ``../shared/data/mapf/`` relative to the repository root (see its README). For every map,
scenario and agent count N the first N agents of the scenario are planned by each planner with the same
time limit; every returned plan is checked by the independent validator (the benchmark fails on an
invalid plan). Reported per (map, N, planner): instances solved, runtime median and worst over all
instances (an unsolved instance counts with its time spent), sum of costs over the 4-connected BFS lower
bound (mean over solved instances) and makespan (mean over solved). Results go to bench/RESULTS.md,
section ``mapf``.

    python3 bench/mapf.py                      # both parts (about 10 min of CPU)
    python3 bench/mapf.py --part lacam         # only the LaCAM* table (about 5 min of CPU)
    python3 bench/mapf.py --quick              # a few instances, no RESULTS.md update
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
sys.path.insert(0, str(ROOT / 'src' / 'omnifleet_core'))

from omnifleet_core.planning import (PlanResult, check_plan, load_map, load_scenario,  # noqa: E402
                                     plan_paths, sum_of_costs_lower_bound)
from omnifleet_core.planning.clock import now, use_clock  # noqa: E402
from omnifleet_core.planning.distance import load_compiled  # noqa: E402
from omnifleet_core.planning.lns import improve_plan  # noqa: E402

load_compiled()          # the compiled core, loaded before the first timed plan

DATA_REL = Path('..') / 'shared' / 'data' / 'mapf'

# (map, scenarios, agent counts)
SUITE = [
    ('warehouse-10-20-10-2-1', [f'warehouse-10-20-10-2-1-generated-{k}' for k in (1, 2, 3)],
     [50, 100, 200, 300, 400]),
    ('random-32-32-10', ['random-32-32-10-random-1'], [25, 50, 100, 150, 200, 300]),
    ('random-32-32-20', ['random-32-32-20-random-1'], [25, 50, 100, 150, 200]),
    ('warehouse-20-40-10-2-2', [f'warehouse-20-40-10-2-2-10000agents-{k}' for k in (1, 2, 3)],
     [100, 200, 400]),
]
QUICK = [
    ('warehouse-10-20-10-2-1', ['warehouse-10-20-10-2-1-generated-1'], [100]),
    ('random-32-32-20', ['random-32-32-20-random-1'], [100]),
]

# The acceptance instances of issue 16, for LaCAM* of the compiled core.
LACAM_SUITE = [
    ('warehouse-10-20-10-2-1', [f'warehouse-10-20-10-2-1-generated-{k}' for k in (1, 2, 3)], [100, 200, 400, 800]),
    ('random-32-32-10', ['random-32-32-10-random-1'], [100, 200, 300, 400]),
    ('warehouse-20-40-10-2-2', [f'warehouse-20-40-10-2-2-10000agents-{k}' for k in (1, 2, 3)], [500, 1000, 2000]),
]
LACAM_QUICK = [('warehouse-10-20-10-2-1', ['warehouse-10-20-10-2-1-generated-1'], [400])]

# LaCAM3 (Kei18/lacam3, C++) as quoted in issue 16, not measured here: (map, N) -> (first plan [s],
# sum of costs / LB after 10 s); None where the issue gives no figure.
LACAM3_QUOTED = {
    ('warehouse-10-20-10-2-1', 100): (None, 1.005),
    ('warehouse-10-20-10-2-1', 200): (None, 1.04),
    ('warehouse-10-20-10-2-1', 400): (0.67, 1.13),
    ('warehouse-10-20-10-2-1', 800): (3.3, None),
    ('warehouse-20-40-10-2-2', 1000): (8.0, None),
}
# The goals: (map, N) -> (first plan within [s] or None, sum of costs / LB at the limit at most)
LACAM_GOALS = {
    ('warehouse-10-20-10-2-1', 100): (None, 1.01),
    ('warehouse-10-20-10-2-1', 200): (None, 1.05),
    ('warehouse-10-20-10-2-1', 400): (2.0, 1.15),
    ('warehouse-10-20-10-2-1', 800): (None, None),
    ('warehouse-20-40-10-2-2', 1000): (30.0, None),
}


@dataclass(frozen=True)
class Planner:
    label: str
    algorithm: str
    refine_time_s: float = 0.0


PLANNERS = [
    Planner('paper', 'paper'),
    Planner('ours (auto)', 'auto'),
    Planner('ours + LNS 2 s', 'auto', 2.0),
]


@dataclass
class Run:
    solved: bool
    runtime_s: float   # on the benchmark's clock (CPU by default)
    wall_s: float
    ratio: float
    makespan: int


CLOCKS = {'cpu': time.process_time, 'wall': time.perf_counter}


def refine(grid, starts, goals, first, refine_time_s: float, time_limit_s: float, clock: str):
    """``first`` followed by LNS, as ``plan_paths(..., refine_time_s=...)`` would do after making it."""
    if not first.solved:
        return first
    stats = dict(first.stats)
    with use_clock(CLOCKS[clock]):
        t0 = now()
        budget = min(refine_time_s, max(0.0, time_limit_s - first.runtime_s))
        paths = improve_plan(grid, starts, goals, first.paths, t0 + budget, stats=stats)
        spent = now() - t0
    stats['first_sum_of_costs'] = first.sum_of_costs
    costs = [len(p) - 1 for p in paths]
    return PlanResult(True, first.algorithm, paths, first.runtime_s + spent, sum(costs), max(costs), '', stats)


def instances(suite, data: Path):
    """(map name, scenario, N, grid, starts, goals, LB) for every instance of ``suite``."""
    for map_name, scens, counts in suite:
        grid = load_map(data / f'{map_name}.map')
        for scen in scens:
            for n in counts:
                agents = load_scenario(data / f'{scen}.scen', n)
                starts = [a.start for a in agents]
                goals = [a.goal for a in agents]
                yield map_name, scen, n, grid, starts, goals, sum_of_costs_lower_bound(grid, starts, goals)


def run_suite(suite, planners, time_limit_s: float, data: Path, clock: str = 'cpu', log=print) -> dict:
    results: dict = {}
    for map_name, scen, n, grid, starts, goals, lb in instances(suite, data):
        first = None
        for planner in planners:
            wall0 = time.perf_counter()
            if planner.refine_time_s > 0 and first is not None and first.algorithm == planner.algorithm:
                # same algorithm and seed: the first plan is the one just made; refine it
                res = refine(grid, starts, goals, first, planner.refine_time_s, time_limit_s, clock)
            else:
                res = plan_paths(grid, starts, goals, algorithm=planner.algorithm,
                                 time_limit_s=time_limit_s, refine_time_s=planner.refine_time_s,
                                 clock=CLOCKS[clock])
                if planner.refine_time_s == 0:
                    first = res
            wall = time.perf_counter() - wall0 + (first.stats.get('wall_s', 0.0)
                                                  if planner.refine_time_s > 0 and first else 0.0)
            res.stats['wall_s'] = wall
            if res.solved:
                check_plan(grid, starts, goals, res.paths)
            run = Run(res.solved, res.runtime_s, wall,
                      res.sum_of_costs / lb if res.solved else float('nan'), res.makespan)
            results.setdefault((map_name, n, planner.label), []).append(run)
            how = res.stats.get('solved_by', '')
            log(f'{map_name:24s} {scen[-12:]:>12s} N={n:4d} {planner.label:16s} '
                f'{"ok " if res.solved else "--"} {res.runtime_s:7.3f} s {clock} (wall {wall:6.3f} s) '
                f'soc/lb {run.ratio:6.4f} makespan {res.makespan:4d} {how}')
    return results


@dataclass
class AnytimeRun:
    solved: bool
    first_s: float       # time to the first plan on the benchmark's clock (the limit when unsolved)
    first_ratio: float   # sum of costs / LB of the first plan
    ratio: float         # ... of the plan at the end
    runtime_s: float
    wall_s: float


def run_lacam_suite(suite, time_limit_s: float, data: Path, clock: str = 'cpu', log=print) -> dict:
    """LaCAM* of the compiled core on every instance, improving its plan until the time limit."""
    results: dict = {}
    for map_name, scen, n, grid, starts, goals, lb in instances(suite, data):
        wall0 = time.perf_counter()
        res = plan_paths(grid, starts, goals, algorithm='lacam', time_limit_s=time_limit_s,
                         refine_time_s=time_limit_s, clock=CLOCKS[clock])
        wall = time.perf_counter() - wall0
        nan = float('nan')
        if res.solved:
            check_plan(grid, starts, goals, res.paths)
            run = AnytimeRun(True, res.stats['first_solution_s'], res.stats['first_sum_of_costs'] / lb,
                             res.sum_of_costs / lb, res.runtime_s, wall)
        else:
            run = AnytimeRun(False, res.runtime_s, nan, nan, res.runtime_s, wall)
        results.setdefault((map_name, n), []).append(run)
        log(f'{map_name:24s} {scen[-12:]:>12s} N={n:4d} {"ok " if res.solved else "--"} first '
            f'{run.first_s:7.3f} s soc/lb first {run.first_ratio:6.4f} end {run.ratio:6.4f} '
            f'({res.runtime_s:.2f} s {clock}, wall {wall:.2f} s; refine rounds '
            f'{res.stats.get("lacam_refine_rounds", 0)}, iterations {res.stats.get("lacam_iterations")})')
    return results


def _fmt(value, spec: str) -> str:
    return '-' if value is None or value != value else format(value, spec)


def lacam_table(results: dict, suite, time_limit_s: float, clock: str) -> str:
    lines = [f'| map | N | solved | first plan median [{clock} s] | first plan worst [{clock} s] | '
             f'SoC / LB first plan (mean) | SoC / LB at {time_limit_s:g} s (mean) | worst | '
             f'LaCAM3 first plan [s] (issue) | LaCAM3 SoC / LB at 10 s (issue) |',
             '| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |']
    for map_name, _scens, counts in suite:
        for n in counts:
            runs = results[(map_name, n)]
            ok = [r for r in runs if r.solved]
            firsts = [r.first_s for r in runs]
            quoted_first, quoted_ratio = LACAM3_QUOTED.get((map_name, n), (None, None))
            lines.append(
                f'| {map_name} | {n} | {len(ok)}/{len(runs)} | {statistics.median(firsts):.3f} | {max(firsts):.3f} | '
                f'{_fmt(statistics.mean(r.first_ratio for r in ok) if ok else None, ".4f")} | '
                f'{_fmt(statistics.mean(r.ratio for r in ok) if ok else None, ".4f")} | '
                f'{_fmt(max(r.ratio for r in ok) if ok else None, ".4f")} | '
                f'{_fmt(quoted_first, "g")} | {_fmt(quoted_ratio, "g")} |')
    return '\n'.join(lines)


def lacam_goal_check(results: dict) -> str:
    out = []
    for (map_name, n), (first_max, ratio_max) in LACAM_GOALS.items():
        runs = results.get((map_name, n))
        if not runs:
            continue
        ok = [r for r in runs if r.solved]
        worst_first = max(r.first_s for r in runs)
        worst_ratio = max((r.ratio for r in ok), default=float('nan'))
        met = len(ok) == len(runs) and (first_max is None or worst_first < first_max) \
            and (ratio_max is None or worst_ratio <= ratio_max)
        target = ', '.join(['every instance solved'] + ([f'first plan < {first_max:g} s'] if first_max else [])
                           + ([f'SoC / LB <= {ratio_max}'] if ratio_max else []))
        out.append(f'- {map_name}, {n} agents (target: {target}): {len(ok)}/{len(runs)} solved, worst first plan '
                   f'{worst_first:.3f} s, worst SoC / LB at the limit {_fmt(worst_ratio, ".4f")}: '
                   f'**{"met" if met else "NOT met"}**')
    return '\n'.join(out)


def command_and_status(args, suite, complete: bool, part: str = '') -> tuple[str, str]:
    """The command that makes a section, and the note of a partial run ('' when complete)."""
    cmd = f'python3 bench/mapf.py{part}' + (f' --time-limit {args.time_limit:g}' if args.time_limit != 10.0 else '') \
        + (f' --clock {args.clock}' if args.clock != 'cpu' else '')
    status = '' if complete else (f'**Partial run** (interrupted or still running): maps done so far: '
                                  f'{", ".join(m for m, _s, _n in suite)}.\n\n')
    return cmd, status


def write_lacam(args, suite, results, elapsed: float, load_before: float, complete: bool) -> None:
    from _results import write_section

    cmd, status = command_and_status(args, suite, complete, ' --part lacam')
    text = (f'## MAPF: LaCAM* of the compiled core on the instances of issue 16\n\n{status}'
            f'Command: `. scripts/env.sh && {cmd}` (data `{DATA_REL}/` from the repository root). '
            f'`plan_paths(grid, starts, goals, algorithm=\'lacam\', time_limit_s={args.time_limit:g}, '
            f'refine_time_s={args.time_limit:g}, clock=time.process_time)`: LaCAM* in the compiled core '
            f'(src/omnifleet_native, single-threaded), its search and iterative refinement improving the plan '
            f'until the limit of {args.time_limit:g} s on the {args.clock} clock; times include the distance '
            f'tables. Every plan passed the independent validator. LB = sum of 4-connected BFS distances. '
            f'LaCAM3 columns: quoted from issue 16 (not measured here; LaCAM3 runs PIBT and its refiners on '
            f'several threads). Ran {elapsed:.0f} s wall on {platform.machine()} with {os.cpu_count()} cores '
            f'(load average {load_before:.1f} at the start, {os.getloadavg()[0]:.1f} at the end).\n\n'
            f'{lacam_table(results, suite, args.time_limit, args.clock)}\n\nGoals (issue 16):\n\n'
            f'{lacam_goal_check(results)}\n')
    write_section('mapf_lacam', text)
    print('wrote bench/RESULTS.md section mapf_lacam' + ('' if complete else ' (partial)'))


def table(results: dict, suite, planners, clock: str) -> str:
    lines = [f'| map | N | planner | solved | runtime median [{clock} s] | runtime worst [{clock} s] | '
             'wall median [s] | sum of costs / LB | makespan |',
             '| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |']
    for map_name, scens, counts in suite:
        for n in counts:
            for planner in planners:
                runs = results[(map_name, n, planner.label)]
                ok = [r for r in runs if r.solved]
                times = [r.runtime_s for r in runs]
                ratio = f'{statistics.mean(r.ratio for r in ok):.4f}' if ok else '-'
                span = f'{statistics.mean(r.makespan for r in ok):.1f}' if ok else '-'
                wall = statistics.median(r.wall_s for r in runs)
                lines.append(f'| {map_name} | {n} | {planner.label} | {len(ok)}/{len(runs)} | '
                             f'{statistics.median(times):.3f} | {max(times):.3f} | {wall:.3f} | {ratio} | {span} |')
    return '\n'.join(lines)


def goal_check(results: dict) -> str:
    """The issue's goals on warehouse-10-20-10-2-1, read from the measured runs."""
    out = []
    label = 'ours (auto)'
    for n, limit_s, ratio_max in ((100, 1.0, 1.02), (300, 10.0, None)):
        runs = results.get(('warehouse-10-20-10-2-1', n, label))
        if not runs:
            continue
        ok = [r for r in runs if r.solved]
        worst = max(r.runtime_s for r in runs)
        worst_ratio = max((r.ratio for r in ok), default=float('nan'))
        met = len(ok) == len(runs) and worst < limit_s and (ratio_max is None or worst_ratio <= ratio_max)
        target = f'< {limit_s:g} s' + (f', <= {ratio_max}x LB' if ratio_max else '')
        out.append(f'- warehouse-10-20-10-2-1, {n} agents, {label} (target {target}): '
                   f'{len(ok)}/{len(runs)} solved, worst runtime {worst:.3f} s, worst sum of costs / LB '
                   f'{worst_ratio:.4f}: **{"met" if met else "NOT met"}**')
    paper_only = []
    more = 0
    for key, runs in results.items():
        map_name, n, label_k = key
        if label_k != 'paper':
            continue
        ours = results.get((map_name, n, label))
        for p_run, o_run in zip(runs, ours or []):
            if p_run.solved and not o_run.solved:
                paper_only.append(f'{map_name} N={n}')
            if o_run.solved and not p_run.solved:
                more += 1
    out.append(f'- instances the paper solves and ours (auto) does not: '
               f'{", ".join(paper_only) if paper_only else "none"}; solved by ours and not by the paper: {more}')
    return '\n'.join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='a few instances, print only')
    parser.add_argument('--part', choices=['all', 'lacam', 'comparison'], default='all',
                        help='lacam: the LaCAM* table of issue 16; comparison: paper vs ours; all: both')
    parser.add_argument('--time-limit', type=float, default=10.0, help='per instance and planner [s]')
    parser.add_argument('--data', type=Path, default=ROOT / DATA_REL, help='MAPF data directory')
    parser.add_argument('--clock', choices=sorted(CLOCKS), default='cpu',
                        help='what the time limit and runtimes are measured on: this process\'s CPU time '
                             '(default; independent of the other jobs on a shared machine) or wall-clock')
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f'mapf benchmark: data directory {args.data} not found (expected {DATA_REL} from the repo root)',
              file=sys.stderr)
        return 2
    if args.part in ('all', 'lacam'):
        suite = LACAM_QUICK if args.quick else LACAM_SUITE
        t0 = time.perf_counter()
        load_before = os.getloadavg()[0]
        results: dict = {}
        for done in range(1, len(suite) + 1):
            results.update(run_lacam_suite(suite[done - 1:done], args.time_limit, args.data, args.clock))
            if not args.quick:
                write_lacam(args, suite[:done], results, time.perf_counter() - t0, load_before,
                            complete=done == len(suite))
        print(lacam_table(results, suite, args.time_limit, args.clock))
        print(lacam_goal_check(results))
    if args.part == 'lacam':
        return 0
    suite = QUICK if args.quick else SUITE
    t0 = time.perf_counter()
    load_before = os.getloadavg()[0]
    results = {}
    for done in range(1, len(suite) + 1):
        results.update(run_suite(suite[done - 1:done], PLANNERS, args.time_limit, args.data, args.clock))
        if not args.quick:
            write(args, suite[:done], results, time.perf_counter() - t0, load_before, complete=done == len(suite))
    print(table(results, suite, PLANNERS, args.clock))
    print(goal_check(results))
    return 0


def write(args, suite, results, elapsed: float, load_before: float, complete: bool) -> None:
    """Write the section (after every map, so that an interrupted run still leaves its results)."""
    from _results import write_section

    body = table(results, suite, PLANNERS, args.clock)
    goals = goal_check(results)
    cmd, status = command_and_status(args, suite, complete)
    text = (f'## MAPF: the paper\'s prioritized planner vs ours\n\n{status}'
            f'Command: `. scripts/env.sh && {cmd}` (data `{DATA_REL}/` from the repository root). '
            f'Time limit {args.time_limit:g} s per instance and planner, measured on the {args.clock} clock '
            f'(`plan_paths(..., clock=time.process_time)` for cpu: the planner\'s own CPU seconds, so that the '
            f'other jobs on the shared machine do not decide success; the planner is single-threaded, so on an '
            f'idle machine wall-clock is the same); runtimes include the distance tables; wall median is '
            f'the wall-clock time seen during this run. Every plan passed the independent validator. '
            f'LB = sum of 4-connected BFS distances. '
            f'"ours (auto)" = prioritized SIPP with priority restarts for 70 % of the limit, then LaCAM; '
            f'"ours + LNS 2 s" = the same plan followed by up to 2 s of LNS refinement (runtime = both; '
            f'the first plan is reused from the auto row, as plan_paths(refine_time_s=2) would make it). '
            f'Ran {elapsed:.0f} s wall on {platform.machine()} with {os.cpu_count()} cores '
            f'(load average {load_before:.1f} at the start, {os.getloadavg()[0]:.1f} at the end: the machine '
            f'was shared).\n\n'
            f'{body}\n\nGoals (issue 6):\n\n{goals}\n')
    write_section('mapf', text)
    print('wrote bench/RESULTS.md section mapf' + ('' if complete else ' (partial)'))


if __name__ == '__main__':
    sys.exit(main())
