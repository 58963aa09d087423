"""`omnifleet track`: one simulated robot follows waypoints with a controller, without ROS (fast).

    scripts/omnifleet track --path square --controller tracker --noise realistic --seed 1 \\
        --json runs/square.json --plots runs/plots
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

COMMAND = 'track'
HELP = 'run one simulated robot through a path with a controller, no ROS; print its figures'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from omnifleet_core.control.base import controller_names
    from omnifleet_core.paths import ALL_PATHS
    from omnifleet_core.sim.noise import noise_profile_names

    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument('--path', choices=list(ALL_PATHS),
                       help='a built-in path: the report\'s four, or an untuned test path')
    which.add_argument('--waypoints', metavar='FILE.yaml', type=Path,
                       help='YAML file: waypoints: [{x:, y:, theta:}, ...]; the robot starts at the '
                            'first pose')
    parser.add_argument('--offset', nargs=2, type=float, default=(0.0, 0.0), metavar=('DX', 'DY'),
                        help='move the path by (DX, DY) [m] in the map; 0.25 0.25 puts the report\'s '
                             'paths on the floor codes (cell centres of the 0.5 m grid), which '
                             'their own coordinates run between (default 0 0)')
    parser.add_argument('--controller', choices=controller_names(), default='tracker')
    parser.add_argument('--noise', choices=noise_profile_names(), default='realistic',
                        help='plant noise profile (config/noise_profiles.yaml)')
    parser.add_argument('--seed', type=int, default=0, help='random seed of the plant')
    parser.add_argument('--max-speed', type=float, default=0.2, metavar='M_S',
                        help='translation speed limit [m/s] (default 0.2)')
    parser.add_argument('--localization', choices=('odom', 'fused'), default='fused',
                        help='pose the controller follows: encoder odometry only, or encoders + gyro '
                             '+ floor fiducials fused (default; the JSON odom samples are then the '
                             'fused estimate)')
    parser.add_argument('--calibration', metavar='FILE', type=Path,
                        help='wheel calibration from `omnifleet calibrate` (fused only): the '
                             'filter starts from these radius scales')
    parser.add_argument('--json', metavar='OUT', type=Path, help='write the run as JSON')
    parser.add_argument('--plots', metavar='DIR', type=Path, help='write the report\'s figures (PNG)')


def summary(record: dict) -> str:
    """A short human-readable account of a run record."""
    status = 'reached the goal' if record['reached'] else 'did NOT reach the goal'
    return (f"track {record['path']}: controller {record['controller']}, noise {record['noise']}, "
            f"seed {record['seed']}: {status} in {record['duration_s']:.2f} s\n"
            f"  cross-track deviation  estimate: max {record['odom_max_deviation_m'] * 1000:.2f} mm, "
            f"RMSE {record['odom_rmse_m'] * 1000:.2f} mm\n"
            f"                     ground truth: max {record['max_deviation_m'] * 1000:.2f} mm, "
            f"RMSE {record['rmse_m'] * 1000:.2f} mm\n"
            f"  final error (ground truth): position {record['final_position_error_m'] * 1000:.2f} mm,"
            f" heading {record['final_heading_error_rad']:.4f} rad")


def run(args: argparse.Namespace) -> int:
    import math
    import sys

    from omnifleet_core.geometry import Pose2D
    from omnifleet_core.paths import load_waypoints, named_path
    from omnifleet_core.robot import DEFAULT_ROBOT
    from omnifleet_core.tracking import run_tracking

    if not (math.isfinite(args.max_speed) and 0 < args.max_speed <= DEFAULT_ROBOT.max_linear_speed_m_s):
        print(f'track: --max-speed must be in (0, {DEFAULT_ROBOT.max_linear_speed_m_s:.3f}] m/s '
              f'(the wheel limit), got {args.max_speed}', file=sys.stderr)
        return 2
    try:
        if args.path:
            waypoints, name = named_path(args.path), args.path
        else:
            waypoints, name = load_waypoints(args.waypoints), args.waypoints.stem
    except (OSError, ValueError) as exc:
        print(f'track: {exc}', file=sys.stderr)
        return 2
    dx, dy = args.offset
    if not (math.isfinite(dx) and math.isfinite(dy)):
        print(f'track: --offset must be two finite numbers [m], got {dx} {dy}', file=sys.stderr)
        return 2
    waypoints = [Pose2D(p.x + dx, p.y + dy, p.theta) for p in waypoints]
    source = None
    if args.localization == 'fused':
        from omnifleet_core.estimation.sim_source import FusedPoseSource, WheelCalibration
        try:
            calibration = WheelCalibration.load(args.calibration) if args.calibration else None
        except (OSError, ValueError) as exc:
            print(f'track: --calibration: {exc}', file=sys.stderr)
            return 2
        source = FusedPoseSource(calibration=calibration)
    elif args.calibration:
        print('track: --calibration needs --localization fused', file=sys.stderr)
        return 2
    result = run_tracking(waypoints, args.controller, args.noise, args.seed, path_name=name,
                          max_speed_mps=args.max_speed, pose_source=source)
    record = result.to_json_dict()
    print(summary(record))
    if source is not None:
        from omnifleet_core.estimation import FiducialGrid
        from omnifleet_core.sim import load_noise_profile
        profile = load_noise_profile(args.noise)
        codes = FiducialGrid(profile.fiducial_grid_m).codes_along(waypoints,
                                                                  profile.fiducial_view_radius_m)
        print(f'  floor codes within view of the path: {len(codes)}; sightings used: '
              f'{source.filter.stats.fiducials_accepted}'
              + ('' if codes else ' (encoders + gyro only: try --offset 0.25 0.25)'))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record), encoding='utf-8')
        print(f'  json: {args.json}')
    if args.plots:
        from omnifleet_core.tracking_plots import plot_run
        for f in plot_run(record, args.plots):
            print(f'  plot: {f}')
    return 0 if result.reached else 1
