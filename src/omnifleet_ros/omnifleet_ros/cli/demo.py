"""omnifleet demo: the main job, in simulation, recorded and reported.

Phase 1, the warehouse mission, on the default warehouse map (0.5 m cells) with four robots:
  1. the fleet planner dispatches robot1..robot4 to their pick-up cells (one FleetMove goal);
  2. robot2 docks to robot1 laterally; the pair carries a long load 4 m down its aisle; undock;
  3. robot4 docks to robot3 longitudinally; the pair carries 3 m down its aisle; undock;
  4. the fleet planner brings all four back to their start cells.
Phase 2, the paper's experiment: one robot drives the report's 2 m square with the report's
go-to-pose controller (`seed`) and with ours (`tracker`), each on a freshly launched robot of the
same seed on an open floor (the square would cross the warehouse's racks), for Table 5.1.
``--sim-serial`` runs both phases with every robot through its own bridge (serial driver), pty and simulated
STM32 running the firmware's C, in one simulated world (``launch --sim-serial``): docking included.
The simulator's collisions (/sim/collisions in every bag) are counted in the report and printed at
the end; any collision fails the demo.
``--shift [MINUTES]`` (default 3) runs a continuous shift instead: ``--robots`` (default 8) robots on
the warehouse map, a seeded stream of tasks (omnifleet_core.fleet.shift.task_stream; a share needs a
docked pair) sent through /fleet/task while the robots move (omnifleet_ros.shift), recorded to
``bag_shift``; the report adds throughput over time, the latency distribution, each robot's
utilisation, the closest approach on ground truth and every task's outcome. It exits 0 only if every
accepted task was delivered or failed with a reason and nothing collided.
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


def _sim_flag(args) -> str:
    """The launcher's simulation mode: in-process robots, or every robot through serial and firmware."""
    return '--sim-serial' if getattr(args, 'sim_serial', False) else '--sim'


def add_arguments(parser) -> None:
    parser.add_argument('--noise', default='realistic', help='plant noise profile (default realistic)')
    parser.add_argument('--seed', type=int, default=1, help='simulator seed (default 1)')
    parser.add_argument('--runs-dir', default='', help='where run directories go (default runs/)')
    parser.add_argument('--domain-id', type=int, default=-1,
                        help='ROS_DOMAIN_ID for the run (default: one no other demo, test or '
                             'benchmark on this machine holds, so the demo never talks to them)')
    parser.add_argument('--sim-serial', action='store_true',
                        help='every robot through its bridge (serial driver) and a simulated STM32 running the '
                             'firmware C on its own pty, in one simulated world')
    parser.add_argument('--skip-warehouse', action='store_true', help='only the paper\'s square')
    parser.add_argument('--skip-square', action='store_true', help='only the warehouse mission')
    parser.add_argument('--shift', nargs='?', const=3.0, type=float, default=None, metavar='MINUTES',
                        help='run a continuous shift of task arrivals for MINUTES (default 3) instead '
                             'of the mission and the square')
    parser.add_argument('--robots', type=int, default=8, help='with --shift: robots (default 8)')
    parser.add_argument('--task-rate', type=float, default=0.0, metavar='PER_MIN',
                        help='with --shift: task arrivals per minute (default 0.6 per robot)')
    parser.add_argument('--pair-share', type=float, default=0.2,
                        help='with --shift: share of tasks that need a docked pair (default 0.2)')
    parser.add_argument('--max-task-cells', type=int, default=0, metavar='N',
                        help='with --shift: short errands, each pick-up within N cells of travel of a '
                             'robot\'s start and its drop-off within N of the pick-up (default: any)')
    parser.add_argument('--localization', choices=('fused', 'odom'), default='',
                        help='with --shift: the robots\' localization (default: the launcher\'s, fused)')
    parser.add_argument('--drain', type=float, default=240.0, metavar='SECONDS',
                        help='with --shift: how long to wait after the last arrival for the open '
                             'tasks to end (default 240)')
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
def _launched(argv: list[str], domain: int, ready_s: float, make_client, stop_s: float = 10.0):
    """``omnifleet launch <argv>`` in ``domain``, up and ready within ``ready_s`` [s], and a client
    from ``make_client()``: yields (launcher, client); both are ended on the way out (each signal,
    SIGINT, SIGTERM, SIGKILL, after ``stop_s`` of grace)."""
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
        launcher.stop(timeout_s=stop_s)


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
    argv = ['launch', _sim_flag(args), '--scenario', str(scenario), '--noise', args.noise,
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
        argv = ['launch', _sim_flag(args), '--scenario', str(floor), '--no-fleet', '--noise', args.noise,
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


def run_shift(run_dir: Path, args, domain: int) -> tuple[bool, dict]:
    """The shift: launch ``args.robots`` robots recording to ``bag_shift``, send the task stream,
    wait for the open tasks; returns (whether every step ran, the shift's data for the report)."""
    from dataclasses import asdict

    from omnifleet_core.fleet.scenario import DEFAULT_MAP, default_scenario
    from omnifleet_core.fleet.shift import shift_figures, task_stream
    from omnifleet_ros.shift import ShiftClient

    if args.robots < 2:
        raise SystemExit('--robots: a shift needs at least 2 robots (pair tasks), got '
                         f'{args.robots}')
    if not (math.isfinite(args.shift) and args.shift > 0):
        raise SystemExit(f'--shift: expected minutes > 0, got {args.shift}')
    scenario = default_scenario(args.robots)
    fits = scenario.grid.inflated(0.15)
    rate = args.task_rate or 0.6 * args.robots
    starts = {scenario.grid.world_to_cell(p.x, p.y) for p in scenario.robots.values()}
    stream = task_stream(fits, args.shift, rate, args.seed, args.pair_share, avoid=starts,
                         max_cells=args.max_task_cells, near=starts)
    _say(f'shift: {len(stream)} tasks over {args.shift:g} min ({rate:g}/min, '
         f'{sum(t.spec.needs_pair for t in stream)} needing a pair) for {args.robots} robots')
    argv = ['launch', '--sim', '--robots', str(args.robots), '--noise', args.noise,
            '--seed', str(args.seed), '--record', str(run_dir / 'bag_shift'),
            '--ready-timeout', str(max(60, 10 * args.robots))]
    if args.localization:
        argv += ['--localization', args.localization]
    if args.dashboard is not None:
        argv += ['--dashboard', str(args.dashboard)]
    shift = {'map': DEFAULT_MAP.name, 'robots': list(scenario.robots), 'minutes': args.shift,
             'seed': args.seed, 'rate_per_min': rate, 'pair_share': args.pair_share,
             'drain_s': args.drain, 'load_before': _load()}
    ok = True
    launched = []
    try:
        # A long shift's bag: the recorder writes its metadata on SIGINT; on a loaded machine that
        # took more than 10 s after 3 minutes of 20 robots (SIGTERM then cut it: no metadata.yaml).
        with _launched(argv, domain, 120 + 15 * args.robots,
                       lambda: ShiftClient(log=lambda t: _say(f'shift: {t}')),
                       stop_s=120.0) as (launcher, client):
            launched.append(launcher)
            _say(f'warehouse up: {args.robots} robots on {DEFAULT_MAP.name}'
                 + (f'; dashboard on http://127.0.0.1:{args.dashboard}/' if args.dashboard else ''))
            records = client.run(stream, args.shift * 60.0, args.drain)
            shift['start_ns'] = client.start_ns
    except (RuntimeError, TimeoutError) as exc:
        _say(f'error: {exc}')
        return False, shift
    finally:
        if launched:           # every node's log, beside the bag
            (run_dir / 'launch.log').write_text(launched[0].output + '\n')
    shift['load_after'] = _load()
    shift['records'] = [asdict(r) for r in records]
    shift['figures'] = shift_figures(records, shift['robots'], args.shift * 60.0)
    ok &= shift['figures']['all_accounted']
    return ok, shift


def _load() -> str:
    return ', '.join(f'{v:.2f}' for v in os.getloadavg())


def run(args) -> int:
    from omnifleet_ros.report import (collision_sections, records_from_run, warehouse_sections,
                                      write_report)
    from omnifleet_ros.testing import unique_domain_id

    started = time.time()
    root = Path(os.environ.get('OMNIFLEET_ROOT', '.'))
    runs = Path(args.runs_dir) if args.runs_dir else root / 'runs'
    run_dir = runs / datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    run_dir.mkdir(parents=True, exist_ok=False)
    # Locked like every test's domain: a demo beside a running test suite (or another demo) never
    # shares its robots' topics.
    domain = args.domain_id if args.domain_id >= 0 else unique_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    _say(f'run directory {run_dir} (ROS_DOMAIN_ID={domain}, noise {args.noise}, seed {args.seed})')
    mission = {'started': datetime.now(timezone.utc).isoformat(timespec='seconds'),
               'noise': args.noise, 'seed': args.seed, 'events': []}
    ok = True
    if args.shift is not None:
        return _finish_shift(run_dir, args, domain, mission, started)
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


def _finish_shift(run_dir: Path, args, domain: int, mission: dict, started: float) -> int:
    from omnifleet_ros.report import collision_sections, shift_sections, write_report

    ok, shift = run_shift(run_dir, args, domain)
    mission['wall_time_s'] = time.time() - started
    mission['shift'] = shift
    (run_dir / 'mission.json').write_text(json.dumps(mission, indent=1))
    sections = []
    if 'figures' in shift:
        try:
            sections = shift_sections(run_dir, shift)
        except Exception as exc:     # e.g. a bag whose recorder was cut short (no metadata)
            _say(f'shift: the bag could not be read: {exc}')
            shift['bag_error'] = str(exc)
            sections = [f'## Shift', '', f'The bag could not be read: {exc}', '']
            ok = False
        f = shift['figures']
        _say(f"shift: {f['accepted']} accepted, {f['delivered']} delivered, {f['failed']} failed, "
             f"{f['canceled']} canceled, {f['open']} open; {f['throughput_per_min']:.2f} tasks/min; "
             f"latency p50 {f['latency_p50_s']:.1f} s, p90 {f['latency_p90_s']:.1f} s, max "
             f"{f['latency_max_s']:.1f} s")
        if f['unaccounted']:
            _say(f"shift: not delivered nor failed with a reason: {', '.join(f['unaccounted'])}")
        if shift.get('closest_approach_m') is not None:
            _say(f"shift: closest approach {shift['closest_approach_m'] * 1000:.0f} mm "
                 f"({' and '.join(shift['closest_pair'])}, ground truth)")
    try:
        collisions_md, collisions = collision_sections(run_dir, ['bag_shift'])
    except Exception as exc:     # the bag is unreadable: nothing is claimed
        collisions_md, collisions = [f'## Collisions', '', f'Not counted: {exc}', ''], []
        ok = False
    (run_dir / 'mission.json').write_text(json.dumps(mission, indent=1))
    report = write_report(run_dir, [], mission, extra_sections=sections + collisions_md)
    for c in collisions:
        _say(f'collision ({c["bag"]}, {c["t_s"]:.1f} s): {c["description"]}')
    _say(f'collisions in simulation: {len(collisions)}')
    ok &= not collisions
    _say(f'finished in {mission["wall_time_s"]:.0f} s: '
         f'{"every accepted task delivered or failed with a reason" if ok else "FAILED"}')
    _say(f'report: {report}')
    print(report)
    return 0 if ok else 1
