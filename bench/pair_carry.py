"""Pair carry benchmark: an 8 m straight carry of a latched pair on odometry only, six-wheel odometry
alone against the six wheels with robot_a's gyro for the heading (omnifleet_core/docking/gyro.py).

    . scripts/env.sh && python3 bench/pair_carry.py [--seeds 20]

Writes the `pair_carry` section of bench/RESULTS.md. Offline loop (omnifleet_core/docking/offline.py
``run_coupled_path``), noise `realistic` (motor gain errors 5 %, wheel radii 1 %, slip, whole-count
encoders, PWM dead zone; the gyro with its +-0.5 deg/s turn-on bias, white noise and bias random
walk). The pair (lateral dock) is driven on its estimated body while the plant's true body is off it
by ``--body-error-deg`` (alternating sign by seed: what the latch froze against the relative-pose
sensor's estimate). With the gyro, the pair stands ``--standstill`` seconds first (robot_a stands
through its dock), over which the bias is estimated. Each seed carries 8 m forward (+x of the pair)
and 8 m sideways (+y), tracker, 0.2 m/s. Figures are ground truth at the end of the carry: the
pair's heading error and its distance from the goal.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_section  # noqa: E402

from omnifleet_core.docking import DockMode, GyroBias  # noqa: E402
from omnifleet_core.docking.offline import run_coupled_path  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402

DEG = math.pi / 180
CARRIES = {'forward (+x)': Pose2D(8.0, 0.0, 0.0), 'sideways (+y)': Pose2D(0.0, 8.0, 0.0)}


def carry(goal: Pose2D, seed: int, gyro: bool, body_error_deg: float, standstill_s: float):
    error = Pose2D(0.0, 0.0, (1 if seed % 2 == 0 else -1) * body_error_deg * DEG)
    r = run_coupled_path([Pose2D(), goal], DockMode.LATERAL, 'realistic', seed, body_error=error,
                         gyro=gyro, standstill_s=standstill_s if gyro else 0.0)
    t = r.truth
    return (r.reached, abs(t.theta) / DEG, math.hypot(t.x - goal.x, t.y - goal.y) * 1000,
            r.duration_s, r.gyro_bias_sigma_rad_s)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--body-error-deg', type=float, default=0.1)
    parser.add_argument('--standstill', type=float, default=20.0, help='standing before [s]')
    parser.add_argument('--no-write', action='store_true', help='print only')
    args = parser.parse_args(argv)
    t0 = time.monotonic()
    rows = ['| carry | heading from | runs | reached | |heading error| [deg] mean / p90 / max '
            '| position error [mm] mean / p90 / max | time [s] mean |', '|' + '---|' * 7]
    durations, sigmas = [], []
    for label, goal in CARRIES.items():
        for gyro in (False, True):
            runs = [carry(goal, s, gyro, args.body_error_deg, args.standstill)
                    for s in range(args.seeds)]
            heading = sorted(r[1] for r in runs)
            position = sorted(r[2] for r in runs)
            p90 = max(0, math.ceil(0.9 * len(runs)) - 1)
            durations += [r[3] for r in runs]
            sigmas += [r[4] for r in runs if r[4] is not None]
            rows.append(f'| {label} | {"six wheels + gyro of robot_a" if gyro else "six wheels"} | '
                        f'{len(runs)} | {sum(r[0] for r in runs)} | '
                        f'{statistics.mean(heading):.2f} / {heading[p90]:.2f} / {heading[-1]:.2f} | '
                        f'{statistics.mean(position):.0f} / {position[p90]:.0f} / {position[-1]:.0f} | '
                        f'{statistics.mean(r[3] for r in runs):.1f} |')
    wall = time.monotonic() - t0
    # The model's bound: the bias filter after the standstill, integrated over the carry.
    model = GyroBias()
    model.variance = max(sigmas) ** 2
    carry_s = max(durations)
    sigma_deg = model.heading_sigma_rad(carry_s) / DEG
    load = Path('/proc/loadavg').read_text().split()[0]
    command = 'python3 bench/pair_carry.py' + (f' --seeds {args.seeds}' if args.seeds != 20 else '')
    body = '\n'.join([
        '## pair_carry: a latched pair\'s 8 m carry on odometry, with and without robot_a\'s gyro',
        '',
        f'Command: `. scripts/env.sh && {command}` ({wall:.0f} s wall, load {load}).',
        'Offline loop (omnifleet_core/docking/offline.py), noise `realistic`; lateral pair, tracker, '
        f'0.2 m/s; the true body off the estimated one by {args.body_error_deg} deg (sign alternating '
        'by seed), as measured at latch in the shift; seeds 0..'
        f'{args.seeds - 1}. Ground truth at the end of the carry. With the gyro the pair stood '
        f'{args.standstill:.0f} s first (robot_a stands through its dock): the bias estimate\'s sigma '
        f'is then {max(sigmas) * 1e6:.0f} urad/s, and the model of docking/gyro.py gives a 1-sigma '
        f'heading error of {sigma_deg:.2f} deg after the {carry_s:.0f} s carry (3 sigma '
        f'{3 * sigma_deg:.2f} deg), almost all from the bias random walk (1e-4 rad/s/sqrt(s)).',
        '',
        *rows,
        '',
        'The six-wheel odometry does not see the turn of wheels that slip (motor gain and wheel '
        'radius errors, and the body error: wheel speeds rigid for the estimate fight on the truth); '
        'the gyro does, up to its bias drift.',
    ])
    print(body)
    if not args.no_write:
        write_section('pair_carry', body)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
