"""One tracking run of the localization benchmark, traced: the fused estimator against the
simulator's truth over time (what bench/localization.py summarises per path).

Every ``--every`` seconds of the run: position and heading error of the estimate and the filter's
sigmas, the pose NEES (3 dof), gyro-bias error and sigma, each wheel's radius-scale error and the
largest sigma, and the sightings used so far.

    python3 bench/localization_trace.py --path circle --seed 2 --mode fused+cal
    python3 bench/localization_trace.py --path square --placement "on codes" --every 2
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from localization import (NOISE, PATHS, PLACEMENTS, TRUE_RADII_SIGMA,  # noqa: E402
                          DiagnosedFusedSource, calibrate, placed)
from omnifleet_core.estimation.sim_source import WheelCalibration  # noqa: E402
from omnifleet_core.geometry import wrap_angle  # noqa: E402
from omnifleet_core.sim import Plant, load_noise_profile  # noqa: E402
from omnifleet_core.tracking import run_tracking  # noqa: E402


class TracedSource(DiagnosedFusedSource):
    def update(self, plant, dt_s):
        pose = super().update(plant, dt_s)
        f, truth = self.filter, plant.true_pose()
        P = f.pose_covariance
        k_true = plant.wheel_radii_m / plant.params.wheel_radius_m
        self.trace.append((plant.time_s, pose.x - truth.x, pose.y - truth.y,
                           wrap_angle(pose.theta - truth.theta), *np.sqrt(np.diag(P)),
                           self.rows[-1][0], f.gyro_bias_rad_s - self.sensors.gyro_bias_rad_s,
                           f.gyro_bias_sigma_rad_s, *(f.radius_scale - k_true),
                           float(np.max(f.radius_scale_sigma)), f.stats.fiducials_accepted))
        return pose

    def reset(self, plant, pose):
        self.trace = []
        super().reset(plant, pose)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--path', choices=PATHS, required=True)
    parser.add_argument('--placement', choices=list(PLACEMENTS), default='report')
    parser.add_argument('--mode', choices=('fused', 'fused+cal', 'fused+true'), default='fused')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--every', type=float, default=5.0, metavar='S',
                        help='print a row every S seconds of the run (default 5)')
    args = parser.parse_args()
    if not (math.isfinite(args.every) and args.every > 0):
        print('--every must be > 0', file=sys.stderr)
        return 2
    waypoints = placed(args.path, args.placement)
    calibration = None
    if args.mode == 'fused+cal':
        calibration, errors = calibrate(args.seed)
        print(f'calibration: {errors}')
    elif args.mode == 'fused+true':
        plant = Plant(waypoints[0], load_noise_profile(NOISE), args.seed)
        calibration = WheelCalibration(
            tuple(float(k) for k in plant.wheel_radii_m / plant.params.wheel_radius_m),
            (TRUE_RADII_SIGMA,) * 3)
    source = TracedSource(calibration=calibration)
    run = run_tracking(waypoints, 'tracker', NOISE, args.seed, path_name=args.path,
                       pose_source=source)
    print(f'{args.path} ({args.placement}), {args.mode}, seed {args.seed}: ground-truth max '
          f'deviation {run.metrics.max_deviation_m * 1000:.2f} mm in {run.duration_s:.1f} s; '
          f'sightings seen {source.seen}, used {source.filter.stats.fiducials_accepted}')
    print('   t [s] | error x, y [mm] th [mrad] | sigma x, y [mm] th [mrad] |  NEES | bias err, '
          'sigma [urad/s] | radius err k1 k2 k3, sigma [ppm] | sightings')
    t0 = source.trace[0][0]
    next_t = 0.0
    for i, r in enumerate(source.trace):
        if r[0] - t0 + 1e-9 < next_t and i != len(source.trace) - 1:
            continue
        next_t += args.every
        print(f'{r[0] - t0:8.1f} | {r[1] * 1e3:6.2f} {r[2] * 1e3:6.2f} {r[3] * 1e3:7.2f} '
              f'| {r[4] * 1e3:5.2f} {r[5] * 1e3:5.2f} {r[6] * 1e3:6.2f} | {r[7]:5.2f} '
              f'| {r[8] * 1e6:7.1f} {r[9] * 1e6:6.1f} '
              f'| {r[10] * 1e6:6.0f} {r[11] * 1e6:6.0f} {r[12] * 1e6:6.0f} {r[13] * 1e6:6.0f} '
              f'| {r[14]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
