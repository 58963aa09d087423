"""Tracking benchmark: the report's four paths, both controllers, noise `realistic`, several seeds.

    . scripts/env.sh && python3 bench/tracking.py [--seeds 10]

Writes the `tracking` section of bench/RESULTS.md: cross-track deviation (max and RMSE) against
odometry (what the paper measured) and against ground truth, completion time, the paper's Table 5.1
beside it, the issue's acceptance checks (tracker <= 3 mm on every path, >= 3x smaller than seed on the
same runs, completion within 10 % of seed's), the same on ground truth with fused localization (the
report paths on the floor codes: the controllers' real accuracy), the paths nobody tuned for, and the
tracker's sensitivity to a drive that differs from the nominal model it was given.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_section  # noqa: E402

from omnifleet_core.estimation.sim_source import FusedPoseSource  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.paths import (PAPER_MAX_DEVIATION_M, PAPER_RMSE_M, REPORT_PATHS,  # noqa: E402
                                  UNTUNED_PATHS, named_path)
from omnifleet_core.sim.noise import load_noise_profile  # noqa: E402
from omnifleet_core.tracking import run_tracking  # noqa: E402

CONTROLLERS = ('seed', 'tracker')


def mm(x: float) -> str:
    return f'{x * 1000:.2f}'


def run_grid(paths, seeds, noise='realistic', **kw):
    """{(path, controller): [TrackingRun per seed]}"""
    out = {}
    for p in paths:
        for c in CONTROLLERS:
            out[(p, c)] = [run_tracking(named_path(p), c, noise, s, path_name=p, **kw) for s in seeds]
    return out


def stat(runs, field):
    values = [getattr(r.metrics, field) for r in runs]
    return statistics.mean(values), max(values)


def table(grid, paths, paper: bool) -> tuple[str, list[str]]:
    head = ('| path | controller | reached | odom max dev [mm] mean / worst | odom RMSE [mm] mean | '
            'truth max dev [mm] mean / worst | truth RMSE [mm] mean | time [s] mean |'
            + (' paper max dev [mm] | paper RMSE [mm] |' if paper else ''))
    sep = '|' + '---|' * (8 + (2 if paper else 0))
    rows = [head, sep]
    checks = []
    for p in paths:
        for c in CONTROLLERS:
            runs = grid[(p, c)]
            om, ow = stat(runs, 'odom_max_deviation_m')
            orm, _ = stat(runs, 'odom_rmse_m')
            tm, tw = stat(runs, 'max_deviation_m')
            trm, _ = stat(runs, 'rmse_m')
            dur = statistics.mean(r.duration_s for r in runs)
            reached = sum(r.reached for r in runs)
            row = (f'| {p} | {c} | {reached}/{len(runs)} | {mm(om)} / {mm(ow)} | {mm(orm)} | '
                   f'{mm(tm)} / {mm(tw)} | {mm(trm)} | {dur:.1f} |')
            if paper:
                row += (f' {mm(PAPER_MAX_DEVIATION_M[p])} | {mm(PAPER_RMSE_M[p])} |'
                        if c == 'seed' else ' | |')
            rows.append(row)
        seed_runs, ours = grid[(p, 'seed')], grid[(p, 'tracker')]
        ratios = [s.metrics.odom_max_deviation_m / t.metrics.odom_max_deviation_m
                  for s, t in zip(seed_runs, ours)]
        times = [t.duration_s / s.duration_s for s, t in zip(seed_runs, ours)]
        worst = max(t.metrics.odom_max_deviation_m for t in ours)
        ok = (worst <= 0.003 and min(ratios) >= 3 and max(times) <= 1.1
              and all(t.reached for t in ours))
        checks.append(f'| {p} | {mm(worst)} | {min(ratios):.1f}x (median {statistics.median(ratios):.1f}x)'
                      f' | {max(times):.3f} | {"pass" if ok else "FAIL"} |')
    return '\n'.join(rows), checks


def on_codes(path: str) -> list[Pose2D]:
    """A report path moved by (0.25, 0.25) m: its corners on floor-code cell centres."""
    return [Pose2D(p.x + 0.25, p.y + 0.25, p.theta) for p in named_path(path)]


def fused_grid(paths, seeds):
    """{(path, controller): [TrackingRun per seed]}, each controller following the fused estimate."""
    return {(p, c): [run_tracking(on_codes(p), c, 'realistic', s, path_name=p,
                                  pose_source=FusedPoseSource()) for s in seeds]
            for p in paths for c in CONTROLLERS}


def fused_table(grid, paths) -> tuple[str, list[str]]:
    """Ground truth with fused localization: the controllers' real accuracy, and its checks."""
    rows = ['| path | controller | reached | truth max dev [mm] mean / worst | truth RMSE [mm] mean | '
            'truth final position error [mm] mean / worst | time [s] mean |', '|' + '---|' * 7]
    checks = []
    for p in paths:
        for c in CONTROLLERS:
            runs = grid[(p, c)]
            tm, tw = stat(runs, 'max_deviation_m')
            trm, _ = stat(runs, 'rmse_m')
            fm, fw = stat(runs, 'final_position_error_m')
            rows.append(f'| {p} | {c} | {sum(r.reached for r in runs)}/{len(runs)} | {mm(tm)} / {mm(tw)} '
                        f'| {mm(trm)} | {mm(fm)} / {mm(fw)} | '
                        f'{statistics.mean(r.duration_s for r in runs):.1f} |')
        seed_runs, ours = grid[(p, 'seed')], grid[(p, 'tracker')]
        ratios = [s.metrics.max_deviation_m / t.metrics.max_deviation_m for s, t in zip(seed_runs, ours)]
        worst = max(t.metrics.max_deviation_m for t in ours)
        final = max(t.metrics.final_position_error_m for t in ours)
        ok = worst <= 0.003 and min(ratios) >= 3 and final <= 0.010 and all(t.reached for t in ours)
        checks.append(f'| {p} | {mm(worst)} | {min(ratios):.1f}x (median {statistics.median(ratios):.1f}x) '
                      f'| {mm(final)} | {"pass" if ok else "FAIL"} |')
    return '\n'.join(rows), checks


def sensitivity(seeds) -> str:
    """Tracker with the nominal drive model (lag 70 ms, dead zone 10 %) on plants that differ."""
    real = load_noise_profile('realistic')
    cases = [
        ('nominal (realistic)', real, {}),
        ('motor lag 100 ms', dataclasses.replace(real, name='lag100', motor_time_constant_s=0.10), {}),
        ('motor lag 40 ms', dataclasses.replace(real, name='lag40', motor_time_constant_s=0.04), {}),
        ('dead zone 15 %', dataclasses.replace(real, name='dz15', pwm_dead_zone=0.15), {}),
        ('dead zone 5 %', dataclasses.replace(real, name='dz5', pwm_dead_zone=0.05), {}),
        ('motor gain error +-10 %', dataclasses.replace(real, name='g10', motor_gain_error=0.10), {}),
        ('timer jitter +-15 ms', real, {'period_jitter_s': 0.015}),
        ('no drive model given', real, {'controller_options': {'motor_time_constant_s': 0.0,
                                                               'pwm_dead_zone': 0.0}}),
    ]
    nominal = {'motor_time_constant_s': 0.07, 'pwm_dead_zone': 0.10}
    paths = ('square', 'circle', 'turn_translate')
    rows = ['| plant differs from the model | worst odom max dev [mm], drive identification on '
            '(default) | identification off | reached (on / off) |', '|---|---|---|---|']
    for label, profile, kw in cases:
        kw = dict(kw)
        options = kw.pop('controller_options', nominal)
        cells, reached = [], []
        for identify in (True, False):
            runs = [run_tracking(named_path(p), 'tracker', profile, s, path_name=p,
                                 controller_options={**options, 'identify_drive': identify}, **kw)
                    for p in paths for s in seeds]
            cells.append(mm(max(r.metrics.odom_max_deviation_m for r in runs)))
            reached.append(f'{sum(r.reached for r in runs)}/{len(runs)}')
        rows.append(f'| {label} | {cells[0]} | {cells[1]} | {" / ".join(reached)} |')
    return '\n'.join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seeds', type=int, default=10, help='plant seeds per cell (default 10)')
    parser.add_argument('--sensitivity-seeds', type=int, default=3)
    parser.add_argument('--fused-seeds', type=int, default=3,
                        help='seeds per cell of the fused-localization ground-truth table (default 3)')
    parser.add_argument('--no-write', action='store_true', help='print only')
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.fused_seeds < 1:
        parser.error('--seeds and --fused-seeds must be >= 1')
    seeds = list(range(args.seeds))
    started = time.time()
    report = run_grid(REPORT_PATHS, seeds)
    untuned = run_grid(UNTUNED_PATHS, seeds)
    ideal = run_grid(REPORT_PATHS, [0], noise='ideal')
    fused_seeds = list(range(args.fused_seeds))
    fused = fused_grid(REPORT_PATHS, fused_seeds)
    sens = sensitivity(list(range(args.sensitivity_seeds)))
    elapsed = time.time() - started

    t_report, c_report = table(report, REPORT_PATHS, paper=True)
    t_untuned, c_untuned = table(untuned, UNTUNED_PATHS, paper=False)
    t_ideal, _ = table(ideal, REPORT_PATHS, paper=False)
    t_fused, c_fused = fused_table(fused, REPORT_PATHS)
    fused_head = ('| path | tracker worst truth max dev [mm] (goal <= 3) | seed / tracker on the same run, '
                  'worst (goal >= 3x) | tracker worst truth final error [mm] (goal <= 10) | |\n'
                  '|---|---|---|---|---|')
    check_head = ('| path | tracker worst odom max dev [mm] (goal <= 3) | seed / tracker on the same '
                  'run, worst (goal >= 3x) | tracker / seed time, worst (goal <= 1.10) | |\n'
                  '|---|---|---|---|---|')
    command = 'python3 bench/tracking.py' + (f' --seeds {args.seeds}' if args.seeds != 10 else '') + (
        f' --sensitivity-seeds {args.sensitivity_seeds}' if args.sensitivity_seeds != 3 else '') + (
        f' --fused-seeds {args.fused_seeds}' if args.fused_seeds != 3 else '')
    md = f"""## tracking

Command: `. scripts/env.sh && {command}` ({elapsed:.0f} s wall on the project machine).
Offline loop (omnifleet_core/tracking.py): plant at 1 kHz, controller at 20 Hz with the measured dt,
wheel odometry from the quantized encoder counts. Max speed 0.2 m/s, position tolerance 10 mm, heading
tolerance 0.02 rad. Seeds {seeds[0]}..{seeds[-1]} per cell; the same seed is the same robot (motor gain
and wheel radius errors) for both controllers. Deviation = distance to the segment between the previous
and the current target; RMSE over all 50 ms control samples. "odom" = against the robot's own wheel
odometry (what the paper measured), "truth" = against the simulator's ground truth. The paper's figures
(Table 5.1, real robot, one run each) are printed beside the seed rows; its RMSE column is implausibly
small beside its maxima (see the notes in report.md).

### Report paths, noise `realistic`

{t_report}

Acceptance (issue 3), per path over all seeds:

{check_head}
{chr(10).join(c_report)}

Ground-truth figures are dominated by odometry drift: a 1 % wheel radius error turns the heading by up
to ~0.5 rad over the 14 m straight line, which neither controller can see with encoders only (the
next table has the fused localization). Against odometry both controllers see the same robot.

### Report paths on the floor codes, fused localization: ground truth

The controllers' real accuracy. Each follows the fused estimate (encoders, gyro, floor codes:
omnifleet_core/estimation, as `omnifleet track --localization fused`) instead of wheel odometry;
the report paths are moved by (0.25, 0.25) m so that their corners lie on code cell centres. Every
figure is ground truth: cross-track deviation, and the final position against the last waypoint
(the controller stops on its estimate within 10 mm). Seeds {fused_seeds[0]}..{fused_seeds[-1]}, noise `realistic`.

{t_fused}

Acceptance on ground truth, per path over these seeds:

{fused_head}
{chr(10).join(c_fused)}

### Paths nobody tuned the tracker for, noise `realistic`

turn_translate: every leg turns 90 to 180 deg while translating, plus a turn in place; uneven_legs:
legs from 5 cm to 3 m at odd angles, heading held at 0.3 rad; acute_corners: a zig-zag with 20 to 35 deg
corners.

{t_untuned}

Acceptance on these paths:

{check_head}
{chr(10).join(c_untuned)}

### Report paths, noise `ideal` (seed 0)

{t_ideal}

The seed's ideal-profile deviation (~30 mm) is its switching threshold S_th = 30 mm: it turns toward the
next waypoint 3 cm before the corner and cuts it.

### Tracker sensitivity: plant differs from the nominal drive model

The tracker is given the nominal model (lag 70 ms, dead zone 10 %; in the last row nothing: lag 0,
dead zone 0) and runs on plants that differ (otherwise the `realistic` profile), on the square, circle
and turn_translate paths, seeds 0..{args.sensitivity_seeds - 1}. With identification on it finds the
plant's lag and dead zone on line (control/drive_model.py); off, it keeps the model it was given.

{sens}
"""
    print(md)
    if not args.no_write:
        write_section('tracking', md)
    failed = [c for c in c_report + c_untuned + c_fused if 'FAIL' in c]
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
