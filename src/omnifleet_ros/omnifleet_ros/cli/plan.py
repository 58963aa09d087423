"""`omnifleet plan`: plan the first N agents of a MovingAI scenario and write the plan as JSON.

Exit status: 0 solved, 1 not solved within the time limit (the JSON is still written with
``solved: false``), 2 bad input (message on stderr). Pure planning: no ROS is started.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

COMMAND = 'plan'
HELP = 'plan collision-free paths for the first N agents of a MovingAI scenario (JSON out)'


def add_arguments(parser) -> None:
    from omnifleet_core.planning.api import DEFAULT_ALGORITHM, Algorithm

    parser.add_argument('--map', required=True, type=Path, help='MovingAI .map or Nav2 .yaml map file')
    parser.add_argument('--scen', required=True, type=Path, help='MovingAI .scen scenario file')
    parser.add_argument('--agents', required=True, type=int, help='plan the first N agents of the scenario')
    parser.add_argument('--time-limit', type=float, default=10.0, metavar='S',
                        help='planning time limit [s] (default 10)')
    parser.add_argument('--algorithm', default=DEFAULT_ALGORITHM.value,
                        choices=[a.value for a in Algorithm],
                        help=f'planner (default {DEFAULT_ALGORITHM.value})')
    parser.add_argument('--refine', type=float, default=0.0, metavar='S',
                        help='after the first plan, spend up to S seconds (within the limit) lowering its '
                             'sum of costs by LNS (default 0)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the randomized restarts (default 0)')
    parser.add_argument('--json', required=True, type=Path, metavar='OUT', help='write the plan here')
    parser.add_argument('--figure', type=Path, metavar='OUT.png', help='also draw the plan into a PNG')


def run(args) -> int:
    from omnifleet_core.planning import (MapFormatError, PlanningError, load_map, load_scenario,
                                         plan_paths)

    try:
        grid = load_map(args.map)
        agents = load_scenario(args.scen, args.agents)
        if not (args.time_limit > 0):
            raise ValueError(f'--time-limit must be > 0 s, got {args.time_limit}')
        starts = [a.start for a in agents]
        goals = [a.goal for a in agents]
        result = plan_paths(grid, starts, goals, algorithm=args.algorithm,
                            time_limit_s=args.time_limit, seed=args.seed, refine_time_s=args.refine)
    except (MapFormatError, PlanningError, ValueError) as exc:
        print(f'omnifleet plan: error: {exc}', file=sys.stderr)
        return 2
    try:
        args.json.write_text(json.dumps(result.to_json_dict()) + '\n', encoding='utf-8')
    except OSError as exc:
        print(f'omnifleet plan: error: cannot write {args.json}: {exc}', file=sys.stderr)
        return 2
    status = 'solved' if result.solved else f'NOT solved ({result.message})'
    print(f'{args.agents} agents on {grid.name}: {status}; algorithm {result.algorithm}, '
          f'{result.runtime_s:.3f} s, sum of costs {result.sum_of_costs}, makespan {result.makespan}')
    if args.figure and result.solved:
        from omnifleet_core.planning.figure import plot_plan
        plot_plan(grid, result.paths, args.figure, starts, goals,
                  title=f'{len(starts)} robots, {result.algorithm}, sum of costs {result.sum_of_costs}')
        print(f'figure: {args.figure}')
    return 0 if result.solved else 1
