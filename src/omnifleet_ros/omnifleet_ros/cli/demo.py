"""omnifleet demo: the main job, in simulation, recorded and reported.

Phase 1, the warehouse mission, on the default warehouse map (0.5 m cells) with four robots:
  1. the fleet planner dispatches robot1..robot4 to their pick-up cells (one FleetMove goal);
  2. robot2 docks to robot1 laterally; the pair carries a long load 4 m down its aisle; undock;
  3. robot4 docks to robot3 longitudinally; the pair carries 3 m down its aisle; undock;
  4. the fleet planner brings all four back to their start cells.
Phase 2, the paper's experiment: one robot drives the report's 2 m square with the report's
go-to-pose controller (`seed`) and with ours (`tracker`), each on a freshly launched robot of the
same seed on an open floor (the square would cross the warehouse's racks), for Table 5.1.
The simulator's collisions (/sim/collisions in every bag) are counted in the report and printed at
the end; any collision fails the demo.
Every topic is recorded to rosbag2 MCAP files in the run directory; the demo prints one line per
event and ends by writing ``runs/<timestamp>/report.md`` and printing its path.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import time
from datetime import datetime, timezone
from pathlib import Path

COMMAND = 'demo'
HELP = 'run the simulated warehouse mission end to end, record bags, write runs/<timestamp>/report.md'

STARTS = {'robot1': (0.25, 0.25, 0.0), 'robot2': (1.25, 0.25, 0.0),
          'robot3': (2.25, 0.25, 0.0), 'robot4': (3.25, 0.25, 0.0)}
PICKUPS = {'robot1': (2.75, 2.25, -math.pi / 2), 'robot2': (3.75, 2.25, -math.pi / 2),
           'robot3': (5.25, 4.25, 0.0), 'robot4': (4.25, 4.25, 0.0)}
# (robot_a, robot_b, lateral, where the pair's reference point carries the load to)
CARRIES = [('robot1', 'robot2', True, (6.9, 2.25, -math.pi / 2)),
           ('robot3', 'robot4', False, (8.1, 4.25, 0.0))]


def add_arguments(parser) -> None:
    parser.add_argument('--noise', default='realistic', help='plant noise profile (default realistic)')
    parser.add_argument('--seed', type=int, default=1, help='simulator seed (default 1)')
    parser.add_argument('--runs-dir', default='', help='where run directories go (default runs/)')
    parser.add_argument('--domain-id', type=int, default=-1,
                        help='ROS_DOMAIN_ID for the run (default: one derived from the pid, so '
                             'the demo never talks to other ROS processes)')
    parser.add_argument('--skip-warehouse', action='store_true', help='only the paper\'s square')
    parser.add_argument('--skip-square', action='store_true', help='only the warehouse mission')
    parser.add_argument('--dashboard', nargs='?', const=8080, type=int, default=None, metavar='PORT',
                        help='also serve the live web dashboard (default port 8080) and keep the '
                             'warehouse running after the mission until Ctrl-C')


def _say(text: str) -> None:
    print(f'[demo {time.strftime("%H:%M:%S")}] {text}', flush=True)


class _Progress:
    """Prints a line when a robot's or a dock's state changes (no flood)."""

    def __init__(self):
        self.last: dict[str, str] = {}

    def fleet(self, msg) -> None:
        for r in msg.feedback.robots:
            if self.last.get(r.name) != r.state:
                self.last[r.name] = r.state
                _say(f'{r.name}: {r.state} (step {r.step}/{r.steps})')

    def dock(self, msg) -> None:
        names = {0: 'staging', 1: 'aligning', 2: 'interlocking', 3: 'coupled'}
        fb = msg.feedback
        state = f'{names.get(fb.state, fb.state)}, retry {fb.retry}'
        if self.last.get('dock') != state:
            self.last['dock'] = state
            _say(f'dock: {state} (lateral {fb.lateral_error_m * 1000:.1f} mm, longitudinal '
                 f'{fb.longitudinal_error_m * 1000:.1f} mm, heading '
                 f'{math.degrees(fb.heading_error_rad):.2f} deg)')


def _record(mission: dict, event, bag: str, label: str = '') -> dict:
    entry = dict(vars(event), bag=bag, label=label)
    mission['events'].append(entry)
    return entry


def _outcome(event) -> str:
    result = event.result or {}
    text = event.outcome
    if result.get('error_msg'):
        text += f': {result["error_msg"]}'
    return text


@contextlib.contextmanager
def _launched(argv: list[str], domain: int, ready_s: float, make_client):
    """``omnifleet launch <argv>`` in ``domain``, up and ready within ``ready_s`` [s], and a client
    from ``make_client()``: yields (launcher, client); both are ended on the way out."""
    from omnifleet_ros.testing import Process, omnifleet_command, ros_env

    launcher = Process(omnifleet_command(*argv), ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready', ready_s)
        client = make_client()
        yield launcher, client
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)


def run_warehouse(run_dir: Path, args, domain: int, mission: dict) -> bool:
    from omnifleet_core.fleet.scenario import DEFAULT_MAP
    from omnifleet_core.geometry import Pose2D
    from omnifleet_ros.mission import FleetMissionClient
    import yaml

    scenario = run_dir / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({
        'map': str(DEFAULT_MAP), 'cell_size_m': 0.5,
        'robots': [{'name': n, 'start': {'x': x, 'y': y, 'theta': t}}
                   for n, (x, y, t) in STARTS.items()]}, sort_keys=False))
    argv = ['launch', '--sim', '--scenario', str(scenario), '--noise', args.noise,
            '--seed', str(args.seed), '--record', str(run_dir / 'bag_warehouse')]
    if args.dashboard is not None:
        argv += ['--dashboard', str(args.dashboard)]
    ok = True
    progress = _Progress()
    try:
        with _launched(argv, domain, 180, FleetMissionClient) as (launcher, client):
            _say(f'warehouse up: {", ".join(STARTS)} on {DEFAULT_MAP.name} (fleet planner, docking)')
            pose = lambda t: Pose2D(*t)  # noqa: E731
            _say('fleet: dispatching every robot to its pick-up cell')
            event = client.fleet_move({n: pose(p) for n, p in PICKUPS.items()},
                                      on_feedback=progress.fleet)
            _record(mission, event, 'bag_warehouse', 'to pick-up')
            _say(f'fleet: {_outcome(event)}')
            ok &= event.outcome == 'succeeded'
            # The carries drive straight down the pick-up aisles: only from the pick-up cells.
            carries = CARRIES if event.outcome == 'succeeded' else []
            if not carries:
                _say('fleet: the robots are not at their pick-up cells: no docking or carrying')
            for robot_a, robot_b, lateral, drop in carries:
                mode = 'laterally' if lateral else 'longitudinally'
                _say(f'dock: {robot_b} docks to {robot_a} {mode}')
                event = client.dock(robot_a, robot_b, lateral, on_feedback=progress.dock)
                _record(mission, event, 'bag_warehouse', f'dock {"lateral" if lateral else "longitudinal"}')
                result = event.result or {}
                if event.outcome != 'succeeded':
                    _say(f'dock: {_outcome(event)}')
                    ok = False
                    continue
                pair = result['coupled_name']
                _say(f'dock: {pair} coupled after {result["retries"]} retries: lateral '
                     f'{result["lateral_error_m"] * 1000:.2f} mm, longitudinal '
                     f'{result["longitudinal_error_m"] * 1000:.2f} mm, heading '
                     f'{math.degrees(result["heading_error_rad"]):.2f} deg')
                _say(f'{pair}: carrying the load to the drop-off at ({drop[0]:.2f}, {drop[1]:.2f})')
                event = client.navigate(pair, [pose(drop)], controller='tracker', max_speed_mps=0.1)
                _record(mission, event, 'bag_warehouse', f'carry {pair}')
                result = event.result or {}
                _say(f'{pair}: {_outcome(event)} (max deviation '
                     f'{result.get("max_deviation_m", float("nan")) * 1000:.1f} mm)')
                ok &= event.outcome == 'succeeded'
                event = client.undock(pair)
                _record(mission, event, 'bag_warehouse', f'undock {pair}')
                _say(f'undock {pair}: {_outcome(event)}')
                ok &= event.outcome == 'succeeded'
            _say('fleet: every robot back to its start cell')
            progress.last.clear()
            event = client.fleet_move({n: pose(p) for n, p in STARTS.items()},
                                      on_feedback=progress.fleet)
            _record(mission, event, 'bag_warehouse', 'return')
            _say(f'fleet: {_outcome(event)}')
            ok &= event.outcome == 'succeeded'
            if args.dashboard is not None:
                _say(f'dashboard on http://127.0.0.1:{args.dashboard}/ : Ctrl-C to end')
                try:
                    while launcher.proc.poll() is None:
                        time.sleep(0.5)
                except KeyboardInterrupt:
                    pass
    except (RuntimeError, TimeoutError) as exc:
        _say(f'error: {exc}')
        ok = False
    return ok


def run_square(run_dir: Path, args, domain: int, mission: dict) -> bool:
    """The report's 2 m square once per controller, each on a freshly launched robot of the same
    seed (the same simulated robot, localized afresh on its start code), as the paper ran each
    experiment from its start: the second run does not inherit the first one's drift."""
    from omnifleet_core.fleet.scenario import write_open_floor_scenario
    from omnifleet_core.geometry import Pose2D
    from omnifleet_core.paths import square_path
    from omnifleet_ros.mission import MissionClient

    start = Pose2D(0.25, 0.25, 0.0)
    square = [Pose2D(start.x + p.x, start.y + p.y, p.theta) for p in square_path()[1:]]
    # On an open floor, as the paper's experiment: the 2 m square would cross the warehouse's racks.
    floor = write_open_floor_scenario(run_dir / 'open_floor', {'robot1': start})
    ok = True
    for controller in ('seed', 'tracker'):
        bag = f'bag_square_{controller}'
        argv = ['launch', '--sim', '--scenario', str(floor), '--no-fleet', '--noise', args.noise,
                '--seed', str(args.seed), '--record', str(run_dir / bag)]
        try:
            with _launched(argv, domain, 120, MissionClient) as (_, client):
                _say(f'robot1: the report\'s 2 m square with the {controller} controller')
                event = client.navigate('robot1', square, controller=controller)
                event.goal['controller'] = controller
                _record(mission, event, bag, 'square')
                result = event.result or {}
                _say(f'robot1: {_outcome(event)} in {(event.end_ns - event.start_ns) * 1e-9:.1f} s, '
                     f'max deviation {result.get("max_deviation_m", float("nan")) * 1000:.1f} mm '
                     f'(as the robot measures it)')
                ok &= event.outcome == 'succeeded'
        except (RuntimeError, TimeoutError) as exc:
            _say(f'error: {exc}')
            ok = False
    return ok


def run(args) -> int:
    from omnifleet_ros.report import (collision_sections, records_from_run, warehouse_sections,
                                      write_report)

    started = time.time()
    root = Path(os.environ.get('OMNIFLEET_ROOT', '.'))
    runs = Path(args.runs_dir) if args.runs_dir else root / 'runs'
    run_dir = runs / datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    run_dir.mkdir(parents=True, exist_ok=False)
    domain = args.domain_id if args.domain_id >= 0 else 100 + os.getpid() % 100
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    _say(f'run directory {run_dir} (ROS_DOMAIN_ID={domain}, noise {args.noise}, seed {args.seed})')
    mission = {'started': datetime.now(timezone.utc).isoformat(timespec='seconds'),
               'noise': args.noise, 'seed': args.seed, 'events': []}
    ok = True
    if not args.skip_warehouse:
        ok &= run_warehouse(run_dir, args, domain, mission)
    if not args.skip_square:
        ok &= run_square(run_dir, args, domain, mission)
    mission['wall_time_s'] = time.time() - started
    (run_dir / 'mission.json').write_text(json.dumps(mission, indent=1))
    bags = sorted({e['bag'] for e in mission['events']})
    collisions_md, collisions = collision_sections(run_dir, bags, mission['events'])
    report = write_report(run_dir, records_from_run(run_dir), mission,
                          extra_sections=warehouse_sections(run_dir, mission) + collisions_md)
    for c in collisions:
        _say(f'collision ({c["bag"]}, {c["t_s"]:.1f} s): {c["description"]}')
    _say(f'collisions in simulation: {len(collisions)}')
    ok &= not collisions
    _say(f'finished in {mission["wall_time_s"]:.0f} s: {"all steps succeeded" if ok else "some steps FAILED"}')
    _say(f'report: {report}')
    print(report)
    return 0 if ok else 1
