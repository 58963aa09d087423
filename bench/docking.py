"""Docking benchmark: soft alignment + latch from random first-stage errors; the coupled pair's tracking.

    . scripts/env.sh && python3 bench/docking.py [--runs 200] [--seeds 10]

Writes the `docking` section of bench/RESULTS.md:
  * per dock mode, over ``--runs`` random first-stage errors (uniform within +-10 cm on x and y of
    robot_a's frame and +-10 deg, around the staging pose; noise profile `realistic`; run i uses
    seed i for the plant, the relative-pose sensor and the error draw): success rate, retries, the
    ground-truth alignment error at the moment of latching (goal: 99 % success, lateral <= 2 mm,
    heading <= 0.5 deg), time to dock (from the start of the fine stage);
  * the report's square scaled to 1 m sides (heading 0, 0.2 m/s, tracker controller): the coupled
    pair's reference point (both modes) next to a single robot, seeds 0..N-1, noise `realistic`.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_section  # noqa: E402

from omnifleet_core.docking import DockMode  # noqa: E402
from omnifleet_core.docking.offline import (random_first_stage_errors, run_coupled_path,  # noqa: E402
                                            run_docking)
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.paths import square_path  # noqa: E402
from omnifleet_core.tracking import run_tracking  # noqa: E402

DEG = math.pi / 180


def square_1m() -> list[Pose2D]:
    return [Pose2D(p.x / 2, p.y / 2, p.theta) for p in square_path()]


def docking_rows(runs: int) -> tuple[list[str], list[str]]:
    head = ('| mode | runs | success | retries (runs with >= 1) | |lateral| at latch [mm] mean / p99 / max '
            '| |gap| at latch [mm] mean / max | |heading| at latch [deg] mean / p99 / max '
            '| time to dock [s] mean / p95 / max | goal met |')
    rows = [head, '|' + '---|' * 9]
    notes = []
    for mode in DockMode:
        results = []
        for i in range(runs):
            error = random_first_stage_errors(1, seed=1000 * int(mode) + i)[0]
            results.append(run_docking(mode, error, 'realistic', seed=i))
        ok = [r for r in results if r.success]
        fails = [r for r in results if not r.success]
        lat = np.array([abs(r.truth_at_latch.misalignment_m) for r in ok]) * 1000
        gap = np.array([abs(r.truth_at_latch.gap_m) for r in ok]) * 1000
        head_deg = np.array([abs(r.truth_at_latch.heading_rad) for r in ok]) / DEG
        times = np.array([r.duration_s for r in ok])
        rate = len(ok) / len(results)
        retried = sum(1 for r in results if r.retries > 0)
        goal = rate >= 0.99 and lat.max() <= 2.0 and head_deg.max() <= 0.5
        # "lateral" = the misalignment across the approach axis (robot_a's x for LATERAL docking).
        rows.append(f'| {mode.name.lower()} | {len(results)} | {100 * rate:.1f} % | '
                    f'{sum(r.retries for r in results)} ({retried}) | '
                    f'{lat.mean():.2f} / {np.percentile(lat, 99):.2f} / {lat.max():.2f} | '
                    f'{gap.mean():.2f} / {gap.max():.2f} | '
                    f'{head_deg.mean():.3f} / {np.percentile(head_deg, 99):.3f} / {head_deg.max():.3f} | '
                    f'{times.mean():.1f} / {np.percentile(times, 95):.1f} / {times.max():.1f} | '
                    f'{"yes" if goal else "NO"} |')
        for r in fails:
            notes.append(f'- {mode.name.lower()} seed {r.seed} failed ({r.error_code.name}): {r.message}')
    return rows, notes


def tracking_rows(seeds: int) -> list[str]:
    path = square_1m()
    head = ('| body | runs | reached | truth max dev [mm] mean / worst | truth RMSE [mm] mean '
            '| odom max dev [mm] mean | final position error [mm] mean | time [s] mean '
            '| fight RMS / max [rad/s] mean |')
    rows = [head, '|' + '---|' * 9]
    cells = [('single robot', None)] + [(f'pair, {m.name.lower()}', m) for m in DockMode]
    for label, mode in cells:
        figures = []
        for s in range(seeds):
            if mode is None:      # the tracker as the single robot's server runs it (defaults)
                r = run_tracking(path, 'tracker', 'realistic', s, path_name='square_1m')
                figures.append((r.reached, r.metrics, r.duration_s, math.nan, math.nan))
            else:
                r = run_coupled_path(path, mode, 'realistic', s)
                figures.append((r.reached, r.metrics, r.duration_s, r.fight_rms_rad_s,
                                r.fight_max_rad_s))
        m = [f[1] for f in figures]
        fight = '-' if mode is None else (f'{statistics.mean(f[3] for f in figures):.4f} / '
                                          f'{statistics.mean(f[4] for f in figures):.4f}')
        rows.append(f'| {label} | {seeds} | {sum(f[0] for f in figures)} | '
                    f'{1000 * statistics.mean(x.max_deviation_m for x in m):.1f} / '
                    f'{1000 * max(x.max_deviation_m for x in m):.1f} | '
                    f'{1000 * statistics.mean(x.rmse_m for x in m):.1f} | '
                    f'{1000 * statistics.mean(x.odom_max_deviation_m for x in m):.2f} | '
                    f'{1000 * statistics.mean(x.final_position_error_m for x in m):.1f} | '
                    f'{statistics.mean(f[2] for f in figures):.1f} | {fight} |')
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=200, help='first-stage errors per dock mode')
    parser.add_argument('--seeds', type=int, default=10, help='seeds of the square tracking runs')
    parser.add_argument('--no-write', action='store_true', help='print only')
    args = parser.parse_args(argv)
    t0 = time.monotonic()
    dock, notes = docking_rows(args.runs)
    t1 = time.monotonic()
    track = tracking_rows(args.seeds)
    t2 = time.monotonic()
    command = 'python3 bench/docking.py' + (f' --runs {args.runs}' if args.runs != 200 else '') \
        + (f' --seeds {args.seeds}' if args.seeds != 10 else '')
    body = '\n'.join([
        '## docking',
        '',
        f'Command: `. scripts/env.sh && {command}` ({t1 - t0:.0f} s + {t2 - t1:.0f} s wall on the '
        'project machine).',
        'Offline loop (omnifleet_core/docking/offline.py): noise `realistic`; robot_a stands, robot_b '
        'starts at its staging pose (15 cm before contact) plus a first-stage error drawn uniformly '
        'within +-10 cm on x and y (robot_a\'s frame) and +-10 deg; the fine stage runs on robot_b\'s '
        'wheel odometry and the simulated relative-pose sensor (20 Hz, sigma 1 mm / 0.2 deg); the '
        'simulated latch engages only inside its capture envelope (5 mm, 1 deg, 0.05 m/s), otherwise '
        'bump, back off, retry (limit 3). Errors are ground truth at the moment of latching; '
        '"lateral" is the misalignment across the approach axis, "gap" the error along it. Time to '
        'dock counts from the start of the fine stage (robot_b at its first-stage pose) to latch.',
        '',
        f'### Soft alignment and latch, {args.runs} first-stage errors per mode',
        '',
        *dock,
        '',
        *(notes or ['No run failed.']),
        '',
        f'### Square scaled to 1 m sides (report 5.5.2 halved), tracker, 0.2 m/s, seeds 0..{args.seeds - 1}',
        '',
        'The pair\'s reference point (midway between the centres) against a single robot\'s centre. '
        'The pair\'s pose comes from the least-squares odometry of its six encoders; one tracker runs '
        'for the pair (drive lag feedforward; dead zone pre-compensated per member wheel; no per-wheel '
        'gain adaptation or drive identification, which model one robot), each member\'s twist is the pair twist at its offset. The fight is the '
        'plant\'s RMS disagreement of the six commanded wheel speeds with the rigid constraint (once '
        'per 50 ms control period; RMS and maximum over the run). Against ground truth the deviation '
        'is mostly odometry drift (wheel radius errors, slip), which six encoders average better than '
        'three.',
        '',
        *track,
    ])
    print(body)
    if not args.no_write:
        write_section('docking', body)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
