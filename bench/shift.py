"""The shift benchmark over ROS 2: ``scripts/demo --shift`` with 20 robots for 10 minutes on the
warehouse map (real processes over Fast DDS, the simulator's ground truth in the bag), and its figures
into the section ``shift`` of bench/RESULTS.md.

    python3 bench/shift.py [--robots 20] [--minutes 10] [--task-rate PER_MIN] [--seed 1] [--no-write]

Each task of the seeded stream (omnifleet_core.fleet.shift.task_stream, 20 % needing a docked pair) is
sent to /fleet/task at its arrival time; after the last arrival the shift waits (``--drain``) for the
open tasks to end. Figures: tasks accepted / delivered / failed, throughput, latency (accepted ->
delivered) p50 / p90 / max, utilisation per robot (min / median / max), ground-truth collisions
(/sim/collisions in the bag), the closest approach of two robots on ground truth (the two robots of a
pair task excepted while they serve it), the load average before and after, and whether the simulator
kept real time: the rate of each robot's ground truth in the bag against the bridges' 50 Hz (the
simulated world runs on the wall clock; a loaded machine steps it less often, in longer steps).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BRIDGE_RATE_HZ = 50.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--robots', type=int, default=20)
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--task-rate', type=float, default=0.0,
                        help='task arrivals per minute (default the demo\'s: 0.6 per robot)')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--drain', type=float, default=300.0)
    parser.add_argument('--noise', default='ideal')
    parser.add_argument('--localization', default='odom', choices=('fused', 'odom'))
    parser.add_argument('--runs-dir', default='')
    parser.add_argument('--no-write', action='store_true', help='print only (a try-out)')
    parser.add_argument('--section', default='shift', help='the section of bench/RESULTS.md')
    parser.add_argument('--from-run', default='', metavar='RUN_DIR',
                        help='write the section from a run directory of an earlier run (its '
                             'options must be given as they were) instead of running')
    parser.add_argument('--exit-code', type=int, default=None, help='with --from-run: its exit code')
    args = parser.parse_args(argv)
    if args.from_run:
        run_dir, code = Path(args.from_run), args.exit_code
    else:
        runs = Path(args.runs_dir or tempfile.mkdtemp(prefix='omnifleet_shift_bench_'))
        command = [str(ROOT / 'scripts' / 'demo'), '--shift', f'{args.minutes:g}', '--robots',
                   str(args.robots), '--seed', str(args.seed), '--drain', f'{args.drain:g}',
                   '--noise', args.noise, '--localization', args.localization, '--runs-dir',
                   str(runs)]
        if args.task_rate:
            command += ['--task-rate', f'{args.task_rate:g}']
        print(' '.join(command), flush=True)
        code = subprocess.call(command)
        run_dirs = sorted(p for p in runs.iterdir() if (p / 'mission.json').exists())
        if not run_dirs:
            print('bench/shift.py: the shift wrote no mission.json', file=sys.stderr)
            return 1
        run_dir = run_dirs[-1]
    mission = json.loads((run_dir / 'mission.json').read_text())
    shift = mission['shift']
    f = shift['figures']
    from_report = (run_dir / 'report.md').read_text()
    collisions = next((line for line in from_report.splitlines() if 'collision(s)** in simulation'
                       in line), '?').split('**')[1]
    rates = shift.get('truth_rate_hz') or {}
    util = sorted(f['utilisation'].values())
    gap = shift.get('closest_approach_m')
    shown_cmd = (f'python3 bench/shift.py --robots {args.robots} --minutes {args.minutes:g} --seed '
                 f'{args.seed}' + (f' --task-rate {args.task_rate:g}' if args.task_rate else ''))
    lines = [
        f"## Shift: {args.robots} robots, {shift['rate_per_min']:g} tasks/min through /fleet/task "
        'over ROS 2', '',
        f'`{shown_cmd}` (runs `scripts/demo --shift {args.minutes:g} --robots {args.robots}` with '
        f'`--noise {args.noise} --localization {args.localization}`; exit code {code}). '
        f"{args.robots} simulated robots, one process per group, on `{shift['map']}`; a seeded stream "
        f"of {shift['rate_per_min']:g} tasks/min for {shift['minutes']:g} min, "
        f"{shift['pair_share'] * 100:.0f} % needing a docked pair, then up to {shift['drain_s']:.0f} s "
        f"for the open tasks; {f['span_s']:.0f} s in all. Load average (1, 5, 15 min) "
        f"{shift['load_before']} before, {shift.get('load_after', '?')} after, on 2 cores shared "
        f'with other work.', '',
        '| accepted | delivered | failed | canceled / open at the end | pair tasks (delivered) | '
        'throughput [tasks/min] | latency p50 / p90 / max [s] | utilisation min / median / max | '
        'collisions (ground truth) | closest approach [mm] |',
        '|---|---|---|---|---|---|---|---|---|---|',
        f"| {f['accepted']} | {f['delivered']} | {f['failed']} | {f['canceled']} / {f['open']} | "
        f"{f['pair_tasks']} ({f['pair_delivered']}) | {f['throughput_per_min']:.2f} | "
        f"{f['latency_p50_s']:.1f} / {f['latency_p90_s']:.1f} / {f['latency_max_s']:.1f} | "
        f"{util[0] * 100:.0f} / {statistics.median(util) * 100:.0f} / {util[-1] * 100:.0f} % | "
        f"{collisions} | {'-' if gap is None else f'{gap * 1000:.0f}'} |", '',
        'Tasks delivered per minute: ' + ', '.join(str(n) for n in f['delivered_per_minute']) + '.',
        '']
    if rates:
        r = sorted(rates.values())
        lines += [f'Simulator step rate (each robot\'s ground truth in the bag; the bridges aim at '
                  f'{BRIDGE_RATE_HZ:g} Hz): min {r[0]:.1f}, median {statistics.median(r):.1f}, '
                  f'max {r[-1]:.1f} Hz.'
                  + ('' if r[0] >= 0.9 * BRIDGE_RATE_HZ else
                     ' The machine did not keep the simulator at its rate: the world advanced on the '
                     'wall clock in longer steps.'), '']
    if f['failed'] or f['unaccounted']:
        reasons = {}
        for rec in shift['records']:
            if rec['state'] == 'failed':
                why = re.sub(r'\(\d+, \d+\)|robot\d+|[\d.]+ s', '#', rec['error_msg'].split('; gave up')[0])
                reasons[why] = reasons.get(why, 0) + 1
        parts = []
        if reasons:
            parts.append('Failures (robots, cells and times as #): ' + '; '.join(
                f'{n} x "{why}"' for why, n in sorted(reasons.items(), key=lambda kv: -kv[1])) + '.')
        if f['unaccounted']:
            parts.append(f"Not ended when the drain was over (canceled then): "
                         f"{len(f['unaccounted'])} tasks.")
        lines += [' '.join(parts), '']
    met = f['all_accounted'] and f['delivered'] == f['accepted'] and collisions.startswith('0 ')
    lines += [('The goal (every accepted task delivered, 0 collisions on ground truth) was met.' if met
               else 'The goal (every accepted task delivered, 0 collisions on ground truth) was NOT met '
                    'in this run.'), '']
    text = '\n'.join(lines)
    print(text)
    print(f'run directory: {run_dir}')
    if not args.no_write:
        sys.path.insert(0, str(ROOT / 'bench'))
        from _results import write_section
        write_section(args.section, text)
        print(f'wrote bench/RESULTS.md section {args.section}')
    return code or 0


if __name__ == '__main__':
    raise SystemExit(main())
