"""`omnifleet lifelong`: play a League of Robot Runners 2023 lifelong instance and write the run as JSON.

Agents get a new errand as they reach the old one (``omnifleet_core.planning.lifelong``): one-step PIBT
planning with a per-step time limit (a late step makes every agent wait and is counted in ``timeouts``),
tasks given by the ``fixed`` rule (the competition's) or the ``free`` allocator. Exit status: 0 the run
finished (JSON written), 2 bad input (message on stderr). Pure planning: no ROS is started.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

COMMAND = 'lifelong'
HELP = 'lifelong MAPF on a League of Robot Runners instance (.map, .agents, .tasks; JSON out)'


def add_arguments(parser) -> None:
    parser.add_argument('--map', required=True, type=Path, help='MovingAI .map (or Nav2 .yaml) map file')
    parser.add_argument('--agents', required=True, type=Path,
                        help='.agents file: a count line, then one start cell (row * width + col) per line')
    parser.add_argument('--tasks', required=True, type=Path,
                        help='.tasks file: a count line, then one errand cell per line, revealed in file order')
    parser.add_argument('--team', required=True, type=int, metavar='N', help='use the first N agents')
    parser.add_argument('--steps', type=int, default=5000, help='steps to play (default 5000)')
    parser.add_argument('--step-time-limit', type=float, default=1.0, metavar='S',
                        help='planning time per step [s, wall-clock] (default 1.0); a late step: all wait')
    parser.add_argument('--reveal', type=int, metavar='K',
                        help='visible unassigned tasks for --assignment free (default 1.5 x N rounded up)')
    parser.add_argument('--assignment', choices=['free', 'fixed'], default='fixed',
                        help='fixed: agent i starts with task i, a finishing agent takes the next task in '
                             'file order (the 2023 rule; default); free: matched among the visible tasks '
                             'by travel distance from where each agent will be free')
    parser.add_argument('--seed', type=int, default=0, help='seed of the planner\'s tie-breaking (default 0)')
    parser.add_argument('--core', choices=['native', 'python'], default='native',
                        help='the step planner: native = the compiled planning core (default), python = the '
                             'reference implementation (same rules, slower)')
    parser.add_argument('--json', required=True, type=Path, metavar='OUT', help='write the run here')


def run(args) -> int:
    from omnifleet_core.planning.lifelong import LifelongInputError, load_instance, run_lifelong

    try:
        if args.steps < 1:
            raise LifelongInputError(f'--steps: must be >= 1, got {args.steps}')
        if not (args.step_time_limit > 0):
            raise LifelongInputError(f'--step-time-limit: must be > 0 s, got {args.step_time_limit}')
        if args.reveal is not None and args.reveal < 1:
            raise LifelongInputError(f'--reveal: must be >= 1, got {args.reveal}')
        if args.team < 1:
            raise LifelongInputError(f'--team: must be >= 1, got {args.team}')
        grid, starts, tasks = load_instance(args.map, args.agents, args.tasks, args.team)
        result = run_lifelong(grid, starts, tasks, args.steps, assignment=args.assignment,
                              reveal=args.reveal, step_time_limit_s=args.step_time_limit, seed=args.seed,
                              core=args.core)
    except LifelongInputError as exc:
        print(f'omnifleet lifelong: error: {exc}', file=sys.stderr)
        return 2
    try:
        args.json.write_text(json.dumps(result.to_json_dict()) + '\n', encoding='utf-8')
    except OSError as exc:
        print(f'omnifleet lifelong: error: cannot write {args.json}: {exc}', file=sys.stderr)
        return 2
    t = result.planning_time_summary()
    print(f'{args.team} agents on {grid.name}, {args.assignment}: {result.tasks_completed} tasks in '
          f'{result.steps} steps (throughput {result.throughput:.3f} per step); planning per step p50 '
          f'{t["p50"] * 1e3:.1f} ms, p99 {t["p99"] * 1e3:.1f} ms, max {t["max"] * 1e3:.1f} ms; '
          f'timeouts {result.timeouts}')
    return 0
