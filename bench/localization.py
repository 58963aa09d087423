"""Localization benchmark: ground-truth tracking accuracy with encoder odometry vs the fused estimate.

For the report's four paths and a turning path (``turn_translate``: every leg turns 90 to 180 deg
while translating), realistic noise, several seeds (a seed is one robot: its wheel radii, motor gains
and gyro), the tracker controller follows
  * ``odom``: encoder odometry only (the navigation issue's behaviour);
  * ``fused``: encoders + gyro + floor fiducials, wheel radii learnt on line from nominal;
  * ``fused+cal``: the same, starting from that robot's ``omnifleet calibrate`` result.
Reported per path and mode: ground-truth cross-track deviation (max: mean and worst over the seeds;
RMSE: mean), the estimate's worst position error against ground truth, fiducial sightings used, and
whether the worst max deviation meets the goals (<= 10 mm, then <= 5 mm). Also: the calibration's
radius and bias errors. Results go to bench/RESULTS.md, section ``localization``.

    python3 bench/localization.py              # 5 seeds (about 10 min on the 2-core machine)
    python3 bench/localization.py --quick      # 1 seed, no RESULTS.md update
"""
from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
sys.path.insert(0, str(ROOT / 'src' / 'omnifleet_core'))

import numpy as np  # noqa: E402

from omnifleet_core.estimation import config_for_profile  # noqa: E402
from omnifleet_core.estimation.calibration import (SimulatedCalibrationRobot,  # noqa: E402
                                                   calibration_pattern, run_calibration)
from omnifleet_core.estimation.sim_source import FusedPoseSource, WheelCalibration  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.paths import named_path  # noqa: E402
from omnifleet_core.sim import Plant, load_noise_profile  # noqa: E402
from omnifleet_core.sim.sensors import RobotSensors  # noqa: E402
from omnifleet_core.tracking import run_tracking  # noqa: E402

PATHS = ['straight', 'square', 'hexagram', 'circle', 'turn_translate']
MODES = ['odom', 'fused', 'fused+cal']
NOISE = 'realistic'


def calibrate(seed: int) -> tuple[WheelCalibration, dict]:
    profile = load_noise_profile(NOISE)
    start = Pose2D(0.25, 0.25, 0.0)
    plant = Plant(start, profile, seed)
    sensors = RobotSensors(plant)
    result, _ = run_calibration(SimulatedCalibrationRobot(plant, sensors, plant.params),
                                config_for_profile(profile, plant.params), calibration_pattern(),
                                start_pose=start)
    true_scale = plant.wheel_radii_m / plant.params.wheel_radius_m
    errors = {'radius_error_pct': float(np.max(np.abs(np.array(result.radius_scale) / true_scale - 1))
                                        * 100),
              'radius_sigma_pct': float(np.max(result.radius_scale_sigma) * 100),
              'bias_error_rad_s': abs(result.gyro_bias_rad_s - sensors.gyro_bias_rad_s),
              'bias_sigma_rad_s': result.gyro_bias_sigma_rad_s}
    return WheelCalibration(result.radius_scale, result.radius_scale_sigma), errors


def run_one(path: str, mode: str, seed: int, calibration: WheelCalibration | None) -> dict:
    source = None
    if mode != 'odom':
        source = FusedPoseSource(calibration=calibration if mode == 'fused+cal' else None)
    run = run_tracking(named_path(path), 'tracker', NOISE, seed, path_name=path, pose_source=source)
    est_err = max(s.estimate.distance_to(s.truth) for s in run.samples)
    used = source.filter.stats.fiducials_accepted if source else 0
    return {'max': run.metrics.max_deviation_m, 'rmse': run.metrics.rmse_m, 'est_err': est_err,
            'reached': run.reached, 'fiducials': used}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--quick', action='store_true', help='1 seed, do not write RESULTS.md')
    args = parser.parse_args()
    seeds = list(range(1 if args.quick else args.seeds))
    t0 = time.time()
    cal, cal_err = {}, {}
    for s in seeds:
        cal[s], cal_err[s] = calibrate(s)
        print(f'calibrated seed {s}: {cal_err[s]}', flush=True)
    rows = {}
    for p in PATHS:
        for m in MODES:
            rows[(p, m)] = [run_one(p, m, s, cal[s]) for s in seeds]
            r = rows[(p, m)]
            print(f'{p:15s} {m:9s} max ' + ' '.join(f'{x["max"] * 1000:6.2f}' for x in r) + ' mm',
                  flush=True)
    wall = time.time() - t0
    mm = 1000.0
    lines = [
        '## Localization: ground truth with encoder odometry vs the fused estimate',
        '',
        f'Command: `python3 bench/localization.py{" --quick" if args.quick else ""}'
        f'{f" --seeds {args.seeds}" if not args.quick and args.seeds != 5 else ""}` '
        f'({len(seeds)} seeds: {seeds[0]}..{seeds[-1]}; tracker controller, noise `{NOISE}`; '
        f'{wall / 60:.1f} min on {platform.machine()}, Python {platform.python_version()}).',
        '',
        'Modes: `odom` encoder odometry only; `fused` encoders + gyro + floor fiducials, radii '
        'learnt on line from nominal (`track --localization fused`, the default); `fused+cal` the '
        'same from the robot\'s `omnifleet calibrate` result (`--calibration FILE`). Deviations '
        'are ground-truth cross-track errors; "est. err" is the worst distance between the pose the '
        'controller followed and the true pose. Goal: worst max <= 10 mm on every path, then 5 mm.',
        '',
        '| path | mode | reached | max dev. mean [mm] | max dev. worst [mm] | RMSE mean [mm] '
        '| est. err worst [mm] | fiducials used (mean) | <= 10 mm | <= 5 mm |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for p in PATHS:
        for m in MODES:
            r = rows[(p, m)]
            worst = max(x['max'] for x in r)
            lines.append(
                f'| {p} | {m} | {sum(x["reached"] for x in r)}/{len(r)} '
                f'| {statistics.mean(x["max"] for x in r) * mm:.2f} | {worst * mm:.2f} '
                f'| {statistics.mean(x["rmse"] for x in r) * mm:.2f} '
                f'| {max(x["est_err"] for x in r) * mm:.2f} '
                f'| {statistics.mean(x["fiducials"] for x in r):.0f} '
                f'| {"yes" if worst <= 0.010 else "no"} | {"yes" if worst <= 0.005 else "no"} |')
    lines += [
        '',
        'Calibration (`omnifleet calibrate`, pattern of 77 s starting on a floor code), per seed: '
        'worst wheel-radius error and the filter\'s sigma, gyro-bias error and sigma.',
        '',
        '| seed | radius error worst [%] | radius sigma [%] | bias error [rad/s] | bias sigma [rad/s] |',
        '| --- | --- | --- | --- | --- |',
    ]
    for s in seeds:
        e = cal_err[s]
        lines.append(f'| {s} | {e["radius_error_pct"]:.4f} | {e["radius_sigma_pct"]:.4f} '
                     f'| {e["bias_error_rad_s"]:.2e} | {e["bias_sigma_rad_s"]:.2e} |')
    lines += [
        '',
        'Where a path never passes within 3 cm of a code (fiducials used 0: the square\'s and '
        'turn_translate\'s legs run along cell borders, the circle between the centres), the fused '
        'pose is encoders + gyro alone: its heading error is then set by the gyro\'s bias random '
        'walk (1e-4 rad/s/sqrt(s)), which only the slip-noisy encoder rotation can track while '
        'driving (with a profile variant without that walk, the calibrated square and circle '
        'deviations drop several-fold), and the mean wheel scale, which straight driving cannot '
        'reveal, comes from the calibration.',
    ]
    text = '\n'.join(lines)
    print(text)
    if not args.quick:
        from _results import write_section
        write_section('localization', text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
