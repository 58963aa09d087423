"""Localization benchmark: ground-truth tracking accuracy with encoder odometry vs the fused estimate.

For the report's four paths and a turning path (``turn_translate``: every leg turns 90 to 180 deg
while translating), realistic noise, several seeds (a seed is one robot: its wheel radii, motor gains
and gyro), the tracker controller follows
  * ``odom``: encoder odometry only (the navigation issue's behaviour);
  * ``fused``: encoders + gyro + floor fiducials, wheel radii learnt on line from nominal;
  * ``fused+cal``: the same, starting from that robot's ``omnifleet calibrate`` result;
  * ``fused+true``: the same, given the robot's true radii (a bound: what a perfect calibration
    gives), on the paths that pass no code.
Two placements of the paths on the floor's code grid (codes at the cell centres of a 0.5 m grid):
  * ``report``: the report's coordinates as map coordinates (the square's legs run along cell
    borders and the circle between the codes: they pass no code);
  * ``on codes``: the same paths moved by (+0.25, +0.25) m, so that they start on a code and their
    axis-parallel legs run along rows of codes (as a warehouse robot drives from code to code).
Reported per path, placement and mode: ground-truth cross-track deviation (max: mean and worst over
the seeds; RMSE: mean), the estimate's worst position error against ground truth, the codes the path
passes within the camera's view and the sightings used, and whether the worst max deviation meets the
goals (<= 10 mm, then <= 5 mm); then the estimator's diagnostics (heading error against its sigma,
NEES, gyro-bias and radius-scale errors against the truth). Also: the calibration's radius and bias
errors. Results go to bench/RESULTS.md, section ``localization``.

    python3 bench/localization.py --seeds 5 --jobs 2    # about 7 min on the 2-core machine
    python3 bench/localization.py --quick               # 1 seed, no RESULTS.md update
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))
sys.path.insert(0, str(ROOT / 'src' / 'omnifleet_core'))

import numpy as np  # noqa: E402

from omnifleet_core.estimation import FiducialGrid, config_for_profile  # noqa: E402
from omnifleet_core.estimation.calibration import (SimulatedCalibrationRobot,  # noqa: E402
                                                   calibration_pattern, run_calibration)
from omnifleet_core.estimation.sim_source import FusedPoseSource, WheelCalibration  # noqa: E402
from omnifleet_core.geometry import Pose2D, wrap_angle  # noqa: E402
from omnifleet_core.paths import named_path  # noqa: E402
from omnifleet_core.sim import Plant, load_noise_profile  # noqa: E402
from omnifleet_core.sim.sensors import RobotSensors  # noqa: E402
from omnifleet_core.tracking import run_tracking  # noqa: E402

PATHS = ['straight', 'square', 'hexagram', 'circle', 'turn_translate']
NOISE = 'realistic'
PLACEMENTS = {'report': (0.0, 0.0), 'on codes': (0.25, 0.25)}
# (path, placement, mode) in table order.
CASES = [(p, 'report', m) for p in PATHS for m in ('odom', 'fused', 'fused+cal')] \
    + [(p, 'report', 'fused+true') for p in ('square', 'circle')] \
    + [(p, 'on codes', m) for p in ('square', 'circle', 'turn_translate')
       for m in ('fused', 'fused+cal')]
TRUE_RADII_SIGMA = 1e-5


def placed(path: str, placement: str) -> list[Pose2D]:
    dx, dy = PLACEMENTS[placement]
    return [Pose2D(p.x + dx, p.y + dy, p.theta) for p in named_path(path)]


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


class DiagnosedFusedSource(FusedPoseSource):
    """The fused source, recording the estimator's errors against the simulator's truth each tick
    (evaluation only: the filter never sees the truth)."""

    def reset(self, plant: Plant, pose: Pose2D) -> None:
        self.rows: list[tuple[float, ...]] = []
        self.seen = 0
        super().reset(plant, pose)

    def _feed(self) -> None:
        for m in self.sensors.take():
            if type(m).__name__ == 'FiducialSighting':
                self.seen += 1
            self.filter.add(m)

    def update(self, plant: Plant, dt_s: float) -> Pose2D:
        pose = super().update(plant, dt_s)
        f, truth = self.filter, plant.true_pose()
        e = np.array([pose.x - truth.x, pose.y - truth.y, wrap_angle(pose.theta - truth.theta)])
        P = f.pose_covariance
        k_true = plant.wheel_radii_m / plant.params.wheel_radius_m
        self.rows.append((float(e @ np.linalg.solve(P, e)), abs(e[2]), math.sqrt(P[2, 2]),
                          f.gyro_bias_rad_s - self.sensors.gyro_bias_rad_s, f.gyro_bias_sigma_rad_s,
                          float(np.max(np.abs(f.radius_scale - k_true))),
                          float(np.max(f.radius_scale_sigma))))
        return pose


def run_one(case: tuple[str, str, str], seed: int, calibration: WheelCalibration | None) -> dict:
    path, placement, mode = case
    waypoints = placed(path, placement)
    source = None
    if mode == 'fused+true':
        plant = Plant(waypoints[0], load_noise_profile(NOISE), seed)
        calibration = WheelCalibration(
            tuple(float(k) for k in plant.wheel_radii_m / plant.params.wheel_radius_m),
            (TRUE_RADII_SIGMA,) * 3)
    if mode != 'odom':
        source = DiagnosedFusedSource(calibration=None if mode == 'fused' else calibration)
    run = run_tracking(waypoints, 'tracker', NOISE, seed, path_name=path, pose_source=source)
    out = {'max': run.metrics.max_deviation_m, 'rmse': run.metrics.rmse_m, 'reached': run.reached,
           'est_err': max(s.estimate.distance_to(s.truth) for s in run.samples),
           'fiducials': source.filter.stats.fiducials_accepted if source else 0,
           'relocalizations': source.filter.stats.relocalizations if source else 0,
           'seen': source.seen if source else 0}
    if source is not None:
        d = np.array(source.rows)
        out.update(nees=float(d[:, 0].mean()), heading_err=float(d[:, 1].max()),
                   heading_sigma=float(d[:, 2].max()), bias_rms=float(np.sqrt(np.mean(d[:, 3] ** 2))),
                   bias_sigma=float(d[:, 4].mean()), k_err=float(d[-1, 5]), k_sigma=float(d[-1, 6]))
    return out


def _calibrate_job(seed: int):
    return seed, calibrate(seed)


def _run_job(job):
    case, seed, calibration = job
    return case, seed, run_one(case, seed, calibration)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=3)
    parser.add_argument('--jobs', type=int, default=1, help='worker processes (default 1)')
    parser.add_argument('--quick', action='store_true', help='1 seed, do not write RESULTS.md')
    parser.add_argument('--paths', nargs='+', choices=PATHS, default=PATHS,
                        help='only these paths (then RESULTS.md is not written)')
    args = parser.parse_args()
    cases = [c for c in CASES if c[0] in args.paths]
    write = not args.quick and args.paths == PATHS
    if args.seeds < 1 or args.jobs < 1:
        print('--seeds and --jobs must be >= 1', file=sys.stderr)
        return 2
    seeds = list(range(1 if args.quick else args.seeds))
    t0 = time.time()
    pool = multiprocessing.get_context('fork').Pool(args.jobs) if args.jobs > 1 else None
    imap = pool.imap_unordered if pool else map
    cal, cal_err = {}, {}
    for s, (c, e) in imap(_calibrate_job, seeds):
        cal[s], cal_err[s] = c, e
        print(f'calibrated seed {s}: {e}', flush=True)
    results: dict[tuple, dict[int, dict]] = {case: {} for case in cases}
    jobs = [(case, s, cal[s]) for case in cases for s in seeds]
    for case, s, r in imap(_run_job, jobs):
        results[case][s] = r
        print(f'{case[0]:15s} {case[1]:9s} {case[2]:10s} seed {s}: max {r["max"] * 1000:7.2f} mm, '
              f'sightings {r["fiducials"]}', flush=True)
    if pool:
        pool.close()
        pool.join()
    wall = time.time() - t0
    grid = FiducialGrid(load_noise_profile(NOISE).fiducial_grid_m)
    view = load_noise_profile(NOISE).fiducial_view_radius_m
    mm = 1000.0
    command = 'python3 bench/localization.py' + (' --quick' if args.quick else f' --seeds {args.seeds}') \
        + (f' --jobs {args.jobs}' if args.jobs > 1 else '')
    lines = [
        '## Localization: ground truth with encoder odometry vs the fused estimate',
        '',
        f'Command: `{command}` ({len(seeds)} seeds: {seeds[0]}..{seeds[-1]}; tracker controller, '
        f'noise `{NOISE}`; {wall / 60:.1f} min wall on {platform.machine()} with {args.jobs} '
        f'process(es), Python {platform.python_version()}).',
        '',
        'Modes: `odom` encoder odometry only; `fused` encoders + gyro + floor fiducials, radii '
        'learnt on line from nominal (`track --localization fused`, the default); `fused+cal` the '
        'same from the robot\'s `omnifleet calibrate` result (`--calibration FILE`); `fused+true` '
        'the same given the robot\'s true radii (sigma 1e-5: the bound a perfect calibration '
        'gives). Placement `report`: the report\'s coordinates in the map; `on codes`: the same path '
        'moved by (+0.25, +0.25) m, starting on a code with its axis-parallel legs along rows of codes. '
        '"codes on path": codes within the camera\'s 3 cm of the path; "sightings used" (mean per '
        'run). Deviations are ground-truth cross-track errors; "est. err" is the worst distance '
        'between the pose the controller followed and the true pose. Goal: worst max <= 10 mm on '
        'every path, then 5 mm.',
        '',
        '| path | placement | mode | reached | max dev. mean [mm] | max dev. worst [mm] '
        '| RMSE mean [mm] | est. err worst [mm] | codes on path | sightings used | <= 10 mm '
        '| <= 5 mm |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for case in cases:
        path, placement, mode = case
        r = [results[case][s] for s in seeds]
        worst = max(x['max'] for x in r)
        lines.append(
            f'| {path} | {placement} | {mode} | {sum(x["reached"] for x in r)}/{len(r)} '
            f'| {statistics.mean(x["max"] for x in r) * mm:.2f} | {worst * mm:.2f} '
            f'| {statistics.mean(x["rmse"] for x in r) * mm:.2f} '
            f'| {max(x["est_err"] for x in r) * mm:.2f} '
            f'| {len(grid.codes_along(placed(path, placement), view))} '
            f'| {statistics.mean(x["fiducials"] for x in r):.0f} '
            f'| {"yes" if worst <= 0.010 else "no"} | {"yes" if worst <= 0.005 else "no"} |')
    lines += [
        '',
        'Estimator diagnostics of the fused modes (each control tick, against the simulator\'s '
        'truth): worst heading error and the filter\'s largest heading sigma; mean NEES of the '
        'pose (x, y, theta; 3 for a consistent filter); RMS error of the gyro-bias estimate and '
        'the filter\'s mean bias sigma; worst wheel-radius-scale error at the end and its sigma.',
        '',
        '| path | placement | mode | heading err worst [mrad] | heading sigma max [mrad] '
        '| NEES mean | bias err RMS [urad/s] | bias sigma mean [urad/s] '
        '| radius err end worst [ppm] | radius sigma end [ppm] |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for case in cases:
        if case[2] == 'odom':
            continue
        r = [results[case][s] for s in seeds]
        lines.append(
            f'| {case[0]} | {case[1]} | {case[2]} | {max(x["heading_err"] for x in r) * 1e3:.2f} '
            f'| {max(x["heading_sigma"] for x in r) * 1e3:.2f} '
            f'| {statistics.mean(x["nees"] for x in r):.2f} '
            f'| {math.sqrt(statistics.mean(x["bias_rms"] ** 2 for x in r)) * 1e6:.0f} '
            f'| {statistics.mean(x["bias_sigma"] for x in r) * 1e6:.0f} '
            f'| {max(x["k_err"] for x in r) * 1e6:.0f} | {max(x["k_sigma"] for x in r) * 1e6:.0f} |')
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
    codeless = [c for c in cases if c[1] == 'report' and c[2] != 'odom'
                and not grid.codes_along(placed(c[0], c[1]), view)]
    on_codes = [c for c in cases if c[1] == 'on codes']

    def worst_of(group):
        return max((results[c][s]['max'] for c in group for s in seeds), default=0.0)

    lines += [
        '',
        'Where a path passes no code (the report placement of the square, the circle and '
        'turn_translate), the fused pose is encoders + gyro alone. Its heading then drifts like a '
        'random walk set by the wheels\' slip (the gyro\'s bias walk, 1e-4 rad/s/sqrt(s), makes '
        'the gyro useful only over seconds): see "heading sigma max" and the `fused+true` rows '
        f'(worst {worst_of([c for c in codeless if c[2] == "fused+true"]) * mm:.1f} mm with a '
        f'perfect calibration; {worst_of(codeless) * mm:.1f} mm over all fused modes there). The same '
        f'paths placed on the codes: worst {worst_of(on_codes) * mm:.1f} mm over their fused modes '
        f'({worst_of([c for c in on_codes if c[2] == "fused+cal"]) * mm:.1f} mm calibrated). See '
        'docs/localization.md, "What limits the accuracy". Re-localizations (a lost filter reset '
        'on two codes that agree): '
        f'{sum(r["relocalizations"] for c in cases for r in results[c].values())} over the '
        f'{sum(len(results[c]) for c in cases)} runs.',
    ]
    text = '\n'.join(lines)
    print(text)
    if write:
        from _results import write_section
        write_section('localization', text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
