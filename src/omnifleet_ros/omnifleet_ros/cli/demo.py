"""omnifleet demo: the main job, in simulation, recorded and reported.

Starts the simulated robots with recording to a rosbag2 MCAP file, drives the mission over ROS 2
(the action servers, exactly as a user's own client would), prints one line per event, then writes
``runs/<timestamp>/report.md`` with the figures and tables and prints its path.

Mission today: robot1 drives the seed report's 2 m square with the report's go-to-pose controller
(`seed`) and then with ours (`tracker`), under the realistic noise profile.
"""
from __future__ import annotations

import json
import os
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

COMMAND = 'demo'
HELP = 'run the simulated mission end to end, record a bag and write runs/<timestamp>/report.md'


def add_arguments(parser) -> None:
    parser.add_argument('--noise', default='realistic', help='plant noise profile (default realistic)')
    parser.add_argument('--seed', type=int, default=1, help='simulator seed (default 1)')
    parser.add_argument('--runs-dir', default='', help='where run directories go (default runs/)')
    parser.add_argument('--domain-id', type=int, default=-1,
                        help='ROS_DOMAIN_ID for the run (default: one derived from the pid, so '
                             'the demo never talks to other ROS processes)')


def _say(text: str) -> None:
    print(f'[demo {time.strftime("%H:%M:%S")}] {text}', flush=True)


def run(args) -> int:
    from omnifleet_core.geometry import Pose2D
    from omnifleet_core.paths import square_path
    from omnifleet_ros.report import records_from_run, write_report
    from omnifleet_ros.testing import Process, omnifleet_command, ros_env

    started = time.time()
    root = Path(os.environ.get('OMNIFLEET_ROOT', '.'))
    runs = Path(args.runs_dir) if args.runs_dir else root / 'runs'
    run_dir = runs / datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    run_dir.mkdir(parents=True, exist_ok=False)
    domain = args.domain_id if args.domain_id >= 0 else 100 + os.getpid() % 100
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    _say(f'run directory {run_dir} (ROS_DOMAIN_ID={domain}, noise {args.noise}, seed {args.seed})')
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '1', '--noise', args.noise,
                                         '--seed', str(args.seed), '--record', str(run_dir / 'bag')),
                       ros_env(domain), 'launch')
    mission = {'started': datetime.now(timezone.utc).isoformat(timespec='seconds'),
               'noise': args.noise, 'seed': args.seed, 'events': []}
    client = None
    code = 0
    try:
        launcher.wait_for_line(r'\[launch\] ready', 120)
        _say('robots up: robot1')
        from omnifleet_ros.mission import MissionClient
        client = MissionClient()
        start = Pose2D(0.25, 0.25, 0.0)
        square = [Pose2D(start.x + p.x, start.y + p.y, p.theta) for p in square_path()[1:]]
        for controller in ('seed', 'tracker'):
            _say(f'robot1: square path (2 m side) with the {controller} controller')
            event = client.navigate('robot1', square, controller=controller)
            event.goal['controller'] = controller
            mission['events'].append(dict(vars(event), label='square'))
            result = event.result or {}
            _say(f'robot1: {event.outcome} in {(event.end_ns - event.start_ns) * 1e-9:.1f} s, '
                 f'max deviation {result.get("max_deviation_m", float("nan")) * 1000:.1f} mm '
                 f'(odometry frame)')
            if event.outcome != 'succeeded':
                code = 1
    except (RuntimeError, TimeoutError) as exc:
        _say(f'error: {exc}')
        code = 1
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
    mission['wall_time_s'] = time.time() - started
    (run_dir / 'mission.json').write_text(json.dumps(mission, indent=1))
    if not (run_dir / 'bag' / 'metadata.yaml').exists():
        _say('error: the bag was not written:\n' + launcher.output_tail(30))
        return 1
    report = write_report(run_dir, records_from_run(run_dir), mission)
    _say(f'report: {report}')
    print(report)
    return code
