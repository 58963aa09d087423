"""Tracking through the serial path against the mock bridge: the report's 2 m square on ground truth.

Per seed, the square runs twice over ROS 2 (one robot, open floor of 5 x 5 m, from (1, 1, 0); noise profile
`realistic` with that seed for both; the tracker at 0.2 m/s; wheel-odometry localization, so the
comparison is of the bridges and what is behind them):
  * `omnifleet launch --sim`: mock_bridge drives the open-loop plant; the launcher gives the navigate
    server the profile's motor lag and dead zone to compensate;
  * `omnifleet launch --sim-serial`: the bridge (serial driver) over a pty to the simulated MCU that runs the
    firmware's C (its wheel PID closes the loop on the same plant); the launcher gives the navigate
    server the robot's identified closed loop (RobotParams.drive_lag_s, drive_dead_zone).
Each run is omnifleet_ros.goal_run's (launch, send the goal, record /robot1/ground_truth), judged by
omnifleet_core.tracking.truth_figures: the farthest the robot came from the square, the RMS distance
while moving, the final position error, and the time from leaving the start to coming to rest.
The two runs of a seed go one after the other, never at once.

    python3 bench/sim_serial_tracking.py              # seeds 0-2, about 8 min; writes section sim_serial_tracking
    python3 bench/sim_serial_tracking.py --seeds 0    # one seed, no RESULTS.md update (--no-write)
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

from omnifleet_core.fleet.scenario import write_open_floor_scenario  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.paths import square_path  # noqa: E402
from omnifleet_core.robot import DEFAULT_ROBOT  # noqa: E402
from omnifleet_core.sim.noise import load_noise_profile  # noqa: E402
from omnifleet_core.tracking import truth_figures  # noqa: E402
from omnifleet_ros.goal_run import navigate_goal_yaml, run_goal_on_launch  # noqa: E402

START = Pose2D(1.0, 1.0, 0.0)      # the square 1 m clear of the floor's edges all round
SPEED_MPS = 0.2
CONTROLLER = 'tracker'
NOISE = 'realistic'
MODES = ('--sim', '--sim-serial')
LIMIT = 1.5          # issue 14: --sim-serial within 1.5 x the --sim figure on the same seed
FIGURES = (('max_deviation_m', 'farthest from the square [mm]', 1000.0),
           ('rmse_m', 'RMSE [mm]', 1000.0),
           ('final_position_error_m', 'final position error [mm]', 1000.0),
           ('moving_s', 'time [s]', 1.0))


def square() -> list[Pose2D]:
    """The report's square (5.5.2: 2 m sides, heading 0), moved to start at START."""
    return [Pose2D(p.x + START.x, p.y + START.y, p.theta) for p in square_path()]


def run(mode: str, seed: int, scenario: Path) -> dict:
    """The square once through ``mode``: its figures on the true track."""
    goal = navigate_goal_yaml(square()[1:], SPEED_MPS, CONTROLLER)
    r = run_goal_on_launch([mode], scenario, goal, noise=NOISE, seed=seed, timeout_s=200)
    if r.code != 0 or len(r.track) < 100:
        raise RuntimeError(f'{mode} seed {seed}: the square failed (send-goal exit {r.code}, '
                           f'{len(r.track)} truth poses):\n{r.out}\n{r.log}')
    f = truth_figures(r.track, r.stamps_s, square())
    return {'max_deviation_m': f.max_deviation_m, 'rmse_m': f.rmse_m,
            'final_position_error_m': f.final_position_error_m, 'moving_s': f.moving_s,
            'goal_s': r.duration_s}


def ratios(results: dict, seeds: list[int]) -> dict:
    """Per figure, per seed: --sim-serial / --sim."""
    return {key: [results[('--sim-serial', s)][key] / max(results[('--sim', s)][key], 1e-9) for s in seeds]
            for key, _label, _scale in FIGURES}


def section(results: dict, seeds: list[int], command: str, started: str, load_before: float,
            load_after: float) -> str:
    profile = load_noise_profile(NOISE)
    r = ratios(results, seeds)
    lines = [
        "## sim_serial_tracking: the report's square through the serial path and through the mock bridge",
        '',
        f'`{command}` ({started}, load average {load_before:.1f} before, {load_after:.1f} after; '
        'the two runs of a seed one after the other). The report\'s 2 m square from (1, 1, 0) on a 5 x 5 m '
        f'open floor, controller `{CONTROLLER}` at {SPEED_MPS} m/s, noise profile `{NOISE}` with the same '
        'seed on both paths, wheel-odometry localization (`--localization odom`); judged on '
        '`/robot1/ground_truth` (omnifleet_core.tracking.truth_figures: distance to the nearest side; '
        'RMSE and time over the motion, from leaving the start to coming to rest). `--sim`: mock_bridge, '
        'open-loop plant; the navigate server compensates the profile\'s lag '
        f'{profile.motor_time_constant_s * 1000:.0f} ms and dead zone {profile.pwm_dead_zone:.2f}. '
        '`--sim-serial`: bridge (serial driver), pty, the firmware\'s C with its wheel PID on the same plant; the '
        f'navigate server compensates the identified closed loop ({DEFAULT_ROBOT.drive_lag_s * 1000:.0f} ms, '
        f'dead zone {DEFAULT_ROBOT.drive_dead_zone:.2f}; section drive_identification).',
        '',
        '| seed | path | ' + ' | '.join(label for _k, label, _s in FIGURES) + ' |',
        '|---|---|' + '---|' * len(FIGURES),
    ]
    for i, seed in enumerate(seeds):
        for mode in MODES:
            row = results[(mode, seed)]
            lines.append(f'| {seed} | `{mode}` | '
                         + ' | '.join(f'{row[k] * s:.1f}' for k, _l, s in FIGURES) + ' |')
        lines.append(f'| {seed} | serial / sim | ' + ' | '.join(f'{r[k][i]:.2f}' for k, _l, _s in FIGURES)
                     + ' |')
    worst = max(r['max_deviation_m'])
    verdict = 'met' if worst <= LIMIT else 'NOT met'
    lines += ['', f'Acceptance (issue 14): `--sim-serial` farthest from the square within {LIMIT} x the '
              f'`--sim` figure on the same seed: worst ratio {worst:.2f}, {verdict} '
              f'(RMSE ratios {", ".join(f"{x:.2f}" for x in r["rmse_m"])}). Both paths follow wheel '
              'odometry, so both figures are mostly its drift (the seed\'s wheel radius errors, slip), '
              'which the ground truth shows and the controller cannot.']
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--no-write', action='store_true', help='print only; do not update bench/RESULTS.md')
    args = parser.parse_args(argv)
    write = not args.no_write and len(args.seeds) >= 3
    command = 'python3 bench/sim_serial_tracking.py' + (
        '' if args.seeds == [0, 1, 2] else ' --seeds ' + ' '.join(map(str, args.seeds)))
    started = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    load_before = os.getloadavg()[0]
    print(f'{started}, load average {load_before:.1f}', flush=True)
    results = {}
    with tempfile.TemporaryDirectory() as workdir:
        scenario = write_open_floor_scenario(workdir, {'robot1': START})
        for seed in args.seeds:
            for mode in MODES:
                row = results[(mode, seed)] = run(mode, seed, scenario)
                print(f'{mode:13s} seed {seed}: ' + ', '.join(f'{label} {row[k] * s:.1f}'
                                                               for k, label, s in FIGURES)
                      + f' (goal {row["goal_s"]:.1f} s wall; load {os.getloadavg()[0]:.1f})', flush=True)
    text = section(results, args.seeds, command, started, load_before, os.getloadavg()[0])
    print(text)
    if write:
        from _results import write_section
        write_section('sim_serial_tracking', text)
    elif not args.no_write:
        print('(fewer than 3 seeds: bench/RESULTS.md not updated)')
    return 0 if max(ratios(results, args.seeds)['max_deviation_m']) <= LIMIT else 1


if __name__ == '__main__':
    sys.exit(main())
