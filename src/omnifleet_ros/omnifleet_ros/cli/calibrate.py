"""`omnifleet calibrate`: drive the calibration pattern and estimate the wheel radii and gyro bias.

    scripts/omnifleet calibrate --noise realistic --seed 3 --out runs/calibration.yaml
    scripts/omnifleet calibrate --robot /robot1 --out robot1.yaml     # a running robot, over ROS

The pattern (omnifleet_core/estimation/calibration.py: stand still, translate along six directions
and back, spin both ways, with stops) runs through the localization filter, which estimates the three
wheel radius scale factors and the gyro bias on line; the result is printed and saved (YAML, or JSON
when the file name ends in .json) for `omnifleet track --calibration FILE` and the localization
node's ``calibration_file``. Without ``--robot`` it drives the simulator in process; with ``--robot NS``
it drives a running robot (its bridge on hardware, or mock_bridge) over its ROS topics (cmd_vel
out; wheel_states, imu, fiducials in). Give it about 1 m of free floor around the start; the pattern
returns to where it started. Either way the pattern talks to the robot only through
``CalibrationRobot`` (command a twist, let time pass, take the measurements).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

COMMAND = 'calibrate'
HELP = 'drive the calibration pattern (simulator) and estimate the wheel radii and the gyro bias'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from omnifleet_core.sim.noise import noise_profile_names

    parser.add_argument('--noise', choices=noise_profile_names(), default='realistic',
                        help='noise profile of the simulated robot; with --robot, the one whose '
                             'sensor figures the filter assumes (realistic: the datasheets)')
    parser.add_argument('--seed', type=int, default=0, help='random seed: which simulated robot')
    parser.add_argument('--repeats', type=int, default=2,
                        help='how often the pattern is driven (default 2, about 77 s)')
    parser.add_argument('--start', type=float, nargs=3, default=(0.25, 0.25, 0.0),
                        metavar=('X', 'Y', 'THETA'),
                        help='start pose in the map frame [m, m, rad] (default: on the floor code '
                             'of cell (0, 0))')
    parser.add_argument('--robot', metavar='NAMESPACE', default='',
                        help='calibrate this running robot over ROS (e.g. /robot1) instead of a '
                             'simulated one; --start is then its pose on the floor grid')
    parser.add_argument('--out', metavar='FILE', type=Path,
                        help='write the result (YAML; JSON if FILE ends in .json)')


def run(args: argparse.Namespace) -> int:
    import math
    import sys

    import yaml

    from omnifleet_core.estimation import config_for_profile
    from omnifleet_core.estimation.calibration import (SimulatedCalibrationRobot,
                                                       calibration_pattern, run_calibration)
    from omnifleet_core.geometry import Pose2D
    from omnifleet_core.sim import Plant, load_noise_profile
    from omnifleet_core.sim.sensors import RobotSensors

    if args.repeats < 1:
        print(f'calibrate: --repeats must be >= 1, got {args.repeats}', file=sys.stderr)
        return 2
    if not all(math.isfinite(v) for v in args.start):
        print(f'calibrate: --start must be 3 finite numbers, got {args.start}', file=sys.stderr)
        return 2
    profile = load_noise_profile(args.noise)
    start = Pose2D(*args.start)
    config = config_for_profile(profile)
    steps = calibration_pattern(repeats=args.repeats)
    if args.robot:
        from omnifleet_ros.calibration_robot import RosCalibrationRobot
        robot = RosCalibrationRobot(args.robot)
        try:
            result, _ = run_calibration(robot, config, steps, start_pose=start)
        except TimeoutError as exc:
            print(f'calibrate: {exc}', file=sys.stderr)
            return 1
        finally:
            robot.close()
        record = {'robot': args.robot, **result.to_dict()}
    else:
        plant = Plant(start, profile, args.seed)
        sensors = RobotSensors(plant)
        result, _ = run_calibration(SimulatedCalibrationRobot(plant, sensors, plant.params), config,
                                    steps, start_pose=start)
        record = {'robot': f'simulated, noise {args.noise}, seed {args.seed}', **result.to_dict()}
    print(f'calibrate: {record["robot"]}: pattern of {result.duration_s:.1f} s, '
          f'{result.fiducials_used} fiducial sightings used')
    for i, (r, s) in enumerate(zip(result.wheel_radius_m, result.wheel_radius_sigma_m), start=1):
        print(f'  wheel {i} radius: {r * 1000:.4f} mm +- {s * 1000:.4f} mm '
              f'(scale {result.radius_scale[i - 1]:.5f})')
    print(f'  gyro bias: {result.gyro_bias_rad_s:+.6f} rad/s +- {result.gyro_bias_sigma_rad_s:.6f} '
          f'({math.degrees(result.gyro_bias_rad_s):+.4f} deg/s)')
    if not args.robot:
        truth = plant.wheel_radii_m
        record['simulator_truth'] = {'wheel_radius_m': [float(v) for v in truth],
                                     'gyro_bias_rad_s': sensors.gyro_bias_rad_s}
        print('  simulator truth (for comparison): radii '
              + ', '.join(f'{v * 1000:.4f}' for v in truth)
              + f' mm; gyro bias {sensors.gyro_bias_rad_s:+.6f} rad/s')
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        if args.out.suffix == '.json':
            args.out.write_text(json.dumps(record, indent=2), encoding='utf-8')
        else:
            args.out.write_text(yaml.safe_dump(record, sort_keys=False), encoding='utf-8')
        print(f'  saved: {args.out}')
    return 0
