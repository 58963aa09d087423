"""Pair carry over DDS on odometry only: dock, then an 8 m carry of the latched pair, judged on ground
truth, with the pair's heading from robot_a's gyro (the default) and, for comparison, from the six
wheels alone (dock_coordinator parameter pair_gyro false).

    . scripts/env.sh && python3 bench/pair_carry_dds.py [--seed 3 5]

Real processes: mock_bridge (2 robots, noise `realistic`, no map), navigate_server and
dock_coordinator following the wheel odometry (what `launch --localization odom` runs; the drive
parameters as the launcher gives them for the mock bridge's open-loop plant). robot2 docks laterally
to robot1 (it starts near its staging pose), then the pair's reference point goes 8 m along +x at
0.2 m/s on /robot1_robot2/navigate_waypoints. Ground truth at the end: the pair's heading error,
its reference point's distance from the goal, the largest distance from the straight line. Writes
the `pair_carry_dds` section of bench/RESULTS.md.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_section  # noqa: E402

from action_msgs.msg import GoalStatus  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from omnifleet_interfaces.action import Dock, NavigateWaypoints  # noqa: E402
from omnifleet_interfaces.msg import Waypoint  # noqa: E402

from omnifleet_core.docking import CoupledBody, DockGeometry, DockMode  # noqa: E402
from omnifleet_core.tracking import drive_compensation_options  # noqa: E402
from omnifleet_ros.conversions import odometry_to_pose  # noqa: E402
from omnifleet_ros.params import drive_arguments  # noqa: E402
from omnifleet_ros.ros_session import RosSession  # noqa: E402
from omnifleet_ros.testing import Process, node_command, ros_env, unique_domain_id  # noqa: E402

DEG = math.pi / 180
ROBOTS = ['robot1', 'robot2']
POSES = [(1.0, 1.0, 0.0), (1.02, 1.47, 0.05)]      # robot2 near its lateral staging pose
CARRY_M = 8.0


def run(gyro: bool, seed: int) -> dict:
    domain = unique_domain_id()
    env = ros_env(domain)
    robots = '[' + ', '.join(ROBOTS) + ']'
    flat = '[' + ', '.join(str(float(v)) for p in POSES for v in p) + ']'
    drive = drive_compensation_options('realistic')
    procs = [
        Process(node_command('mock_bridge', '-p', f'robots:={robots}', '-p', f'initial_poses:={flat}',
                             '-p', 'noise_profile:=realistic', '-p', f'seed:={seed}'),
                env, 'mock_bridge'),
        Process(node_command('navigate_server', '-p', f'robots:={robots}',
                             *drive_arguments(drive, 'drive_')), env, 'navigate_server'),
        Process(node_command('dock_coordinator', '-p', f'robots:={robots}',
                             *drive_arguments({'pwm_dead_zone': drive['pwm_dead_zone']}),
                             '-p', f'pair_gyro:={"true" if gyro else "false"}'),
                env, 'dock_coordinator'),
    ]
    session = None
    try:
        for p in procs:
            p.wait_for_line(r': ready', 60)
        session = RosSession('pair_carry_bench', domain)
        truth = {}
        for r in ROBOTS:
            session.node.create_subscription(
                Odometry, f'/{r}/ground_truth',
                lambda m, r=r: truth.__setitem__(r, odometry_to_pose(m)), 5)
        dock = session.action_client(Dock, '/fleet/dock')
        pair = session.action_client(NavigateWaypoints, '/robot1_robot2/navigate_waypoints',
                                     watch_rejections=False)
        session.spin_while_not(lambda: dock.server_is_ready() and len(truth) == 2, 60,
                               'dock coordinator or ground truth not up')
        t_dock = time.monotonic()
        handle = session.goal_response(dock.send_goal_async(Dock.Goal(
            robot_a='robot1', robot_b='robot2', mode=int(DockMode.LATERAL))), 20, 'dock goal')
        response = session.goal_result(handle, 200)
        if response.status != GoalStatus.STATUS_SUCCEEDED:
            raise RuntimeError(f'dock failed: {response.result.error_msg}')
        dock_s = time.monotonic() - t_dock
        body = CoupledBody.from_relative(truth['robot2'].relative_to(truth['robot1']))
        start = body.pair_pose_from_a(truth['robot1'])
        goal_pose = (start.x + CARRY_M, start.y, 0.0)
        goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=goal_pose[0], y=goal_pose[1], theta=0.0)],
                                      max_speed_mps=0.2)
        session.spin_while_not(pair.server_is_ready, 20, 'the pair\'s navigate server')
        track = []
        t0 = time.monotonic()
        handle = session.goal_response(pair.send_goal_async(goal), 20, 'pair goal')
        future = handle.get_result_async()
        while not future.done() and time.monotonic() - t0 < 150:
            session.spin_for(0.1)
            track.append(body.pair_pose_from_a(truth['robot1']))
        if not future.done():
            raise RuntimeError('the carry did not end within 150 s')
        result = future.result()
        end = body.pair_pose_from_a(truth['robot1'])
        return {'gyro': gyro, 'status': result.status, 'message': result.result.error_msg,
                'dock_s': dock_s, 'carry_s': time.monotonic() - t0,
                'start_heading_deg': start.theta / DEG, 'heading_deg': end.theta / DEG,
                'position_mm': 1000 * math.hypot(end.x - goal_pose[0], end.y - goal_pose[1]),
                'lateral_max_mm': 1000 * max(abs(p.y - start.y) for p in track),
                'estimate_deg': result.result.final_pose.theta / DEG}
    finally:
        if session is not None:
            session.close()
        for p in reversed(procs):
            p.stop()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seed', type=int, nargs='+', default=[3, 5])
    parser.add_argument('--no-write', action='store_true')
    args = parser.parse_args(argv)
    load = Path('/proc/loadavg').read_text().split()[0]
    t0 = time.monotonic()
    runs = [(seed, run(gyro, seed)) for seed in args.seed for gyro in (False, True)]
    wall = time.monotonic() - t0
    rows = ['| seed | pair heading from | carry ended | dock [s] | carry [s] | true heading at start / end '
            '[deg] | estimated heading at end [deg] | position error at end [mm] '
            '| largest distance from the line [mm] |', '|' + '---|' * 9]
    for seed, r in runs:
        ended = 'arrived' if r['status'] == GoalStatus.STATUS_SUCCEEDED else r['message']
        rows.append(f'| {seed} | {"six wheels + gyro of robot1" if r["gyro"] else "six wheels"} | {ended} | '
                    f'{r["dock_s"]:.0f} | {r["carry_s"]:.0f} | {r["start_heading_deg"]:+.2f} / '
                    f'{r["heading_deg"]:+.2f} | {r["estimate_deg"]:+.2f} | {r["position_mm"]:.0f} | '
                    f'{r["lateral_max_mm"]:.0f} |')
    command = 'python3 bench/pair_carry_dds.py' + (
        ' --seed ' + ' '.join(map(str, args.seed)) if args.seed != [3, 5] else '')
    body = '\n'.join([
        '## pair_carry_dds: a latched pair\'s 8 m carry over DDS on odometry only',
        '',
        f'Command: `. scripts/env.sh && {command}` ({wall:.0f} s wall, load {load} before).',
        'mock_bridge (noise `realistic`, seeds as shown), navigate_server and dock_coordinator on the '
        'wheel odometry (as `launch --localization odom`); robot2 docks laterally to robot1, then the '
        'pair goes 8 m along +x at 0.2 m/s on /robot1_robot2/navigate_waypoints. Ground truth; the '
        'pair\'s heading goal is 0.',
        '',
        *rows,
    ])
    print(body)
    if not args.no_write:
        write_section('pair_carry_dds', body)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
