"""omnifleet launch: start simulated robots (and, with a scenario, the fleet) and keep them running.

    scripts/omnifleet launch --sim --robots 3 [--noise realistic] [--seed 0] [--record runs/bag]
    scripts/omnifleet launch --sim --robots 2 --dashboard [PORT]     (web view at http://localhost:8080/)
    scripts/omnifleet launch --sim-serial [--serial-faults corrupt=0.01,drop=0.01] --robots 2

Starts, for each group of robots, one ``mock_bridge`` and one ``navigate_server`` process (robots in
their own namespaces /robot1, /robot2, ...), and one ``dock_coordinator`` (/fleet/dock, /fleet/undock),
prints a line containing ``ready`` once every node is up and every robot's action server and odometry
are visible over DDS, and ends every child process on Ctrl-C or SIGTERM. ``--group-size K`` hosts K
robots per process (default 25: one timer stepping many robots scales best here, and two robots can
only dock when one simulator process hosts both). ``--sim-serial`` runs every robot through its own
``bridge`` (serial driver) and its own simulated STM32 running the firmware's C on its own pty, all in one
simulated world (omnifleet_ros.sim_serial): they meet, collide and dock as with ``--sim``.

The fleet: the launcher also starts one ``fleet_planner`` (``/fleet/move``) and one
``task_dispatcher`` (``/fleet/task``, the task queue) on the map (and waits for /fleet/move and
/fleet/task before it prints ``ready``; ``--no-fleet`` leaves both out, ``--no-tasks`` the
dispatcher, ``--no-docking`` the dock coordinator: fewer processes where nobody uses them, e.g. in
tests of FleetMove alone). It follows the same pose
as the navigate servers (``--localization``). Robots come from ``--scenario FILE.yaml`` (map and
start poses; see omnifleet_core.fleet.scenario) or ``--robots N`` on the default warehouse map
(robot1 at (0.25, 0.25), then along +x on the top aisle's free cells, then the other aisles).
The launcher prints each child's pid (``started NAME pid N``).

Supervision: once ready, a node process that dies is started again (omnifleet_ros.supervisor:
0.5 s, then 1, 2, 4, 8 s for deaths in a row, at most 5 restarts in 60 s), each death logged with its
exit code or signal and each restart with the new pid (``restarted NAME pid N``); ``--no-respawn``
leaves a dead node dead. A restarted node takes its state up again: the navigate server and the
fleet planner from the robots' topics; the simulator and the localization from their state files
(in a temporary directory of the launch, in /dev/shm where it exists, removed at its end): the
simulated world's true poses and encoder counts (the robots stand where they were, wheels at rest),
and the localization's estimate with the encoder counts it was taken at.

Stopping: SIGINT or SIGTERM, also during the start-up (the waits for ready give up on it), stops
the launcher: no node is restarted from then on; each gets SIGINT, SIGTERM after its grace
(``--stop-grace``, default 10 s; the recorder ``RECORDER_STOP_GRACE_S`` to close its bag), SIGKILL 2 s
later, each escalation logged with the node's name (omnifleet_ros.supervisor); a second signal ends
the graces at once. The launcher then ends within the longest grace + 5 s. Exit code: 0 when every
node ended on SIGINT after ready (``[launch] stopped: every node ended on SIGINT with code 0``), 130 /
143 for such a stop during the start-up, 1 on an error, ``EXIT_UNCLEAN_STOP`` (3) when a node had to
be killed or failed, or the bag has no metadata.yaml (``[launch] stopped, not clean: ...``).

Collisions: the simulators collide robots with the map's blocked cells and edge (the same map file
the fleet planner gets, also with ``--no-fleet``) and with each other; each collision is logged and published on /sim/collisions, and the launcher
says how many there were when it stops (``[launch] stopping: N collision(s) in simulation``).

Split deployment (a computer per robot and a central one): ``--role robot --robot robot1`` starts
that robot's share only (its simulator hosting it alone, or with ``--sim-serial`` its world with
its simulated MCU and its bridge; its localization with ``--localization fused``; its navigate server; node names end in
the robot's name) and prints ``ready`` once its navigate server says on /diagnostics that it holds a
pose; ``--role fleet`` starts the fleet planner, the task dispatcher, the dashboard if asked and
``contact_watch`` (contacts between robots, whose simulators are now apart, seen on their ground
truth: reported, not stopped) and prints ``ready`` once every robot's navigate server and pose and
the fleet planner's pose of each are seen over DDS. Every machine gets the same ``--scenario`` or
``--robots N`` (each robot's start pose). Docking needs both robots in one simulator: the split has
no dock coordinator, docking stays with ``--role all``.
"""
from __future__ import annotations

import argparse
import math
import os
import secrets
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

COMMAND = 'launch'
ROLES = ('all', 'robot', 'fleet')
DOCK_WATCH_MAX_ROBOTS = 6     # above this, the dock coordinator follows a robot from its first dock
RECORDER_STOP_GRACE_S = 20.0  # the recorder's time to close its bag after SIGINT
EXIT_UNCLEAN_STOP = 3         # stopped, but a node had to be killed or failed, or the bag is not closed
HELP = 'start simulated robots (mock bridge + navigate server per robot); prints "ready"'


def add_arguments(parser) -> None:
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument('--sim', action='store_true',
                      help='simulated robots (the plant simulator stands in for the hardware)')
    mode.add_argument('--sim-serial', action='store_true',
                      help='each robot through its bridge (serial driver) and a simulated STM32 on a pty')
    parser.add_argument('--serial-faults', default='', metavar='SPEC',
                        help='with --sim-serial: link faults, e.g. corrupt=0.01,drop=0.01,garbage=0.5')
    parser.add_argument('--robots', type=int, default=1,
                        help='number of robots on the default warehouse map (default 1)')
    parser.add_argument('--scenario', metavar='FILE.yaml', default='',
                        help='map and robots with their start poses (instead of --robots)')
    parser.add_argument('--no-fleet', action='store_true',
                        help='do not start the fleet planner (nor the task dispatcher)')
    parser.add_argument('--no-tasks', action='store_true',
                        help='do not start the task dispatcher (/fleet/task)')
    parser.add_argument('--no-docking', action='store_true',
                        help='do not start the dock coordinator (/fleet/dock, /fleet/undock)')
    parser.add_argument('--bridge-rate', type=float, default=50.0,
                        help='simulator step rate of the mock bridges [Hz] (default 50)')
    parser.add_argument('--odom-rate', type=float, default=0.0,
                        help='odometry, wheel and gyro rate of the robots [Hz]: the mock bridges\' '
                             'odom_rate_hz (at most --bridge-rate) and, with --sim-serial, the serial '
                             'bridges\' (default: --bridge-rate; the serial bridges\' own 50 Hz)')
    parser.add_argument('--noise', default='realistic', help='plant noise profile (default realistic)')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed (default 0)')
    parser.add_argument('--group-size', type=int, default=0,
                        help='robots per process (default 25; docking needs both robots in one)')
    parser.add_argument('--controller', default='', help='default controller of the navigate servers')
    parser.add_argument('--localization', choices=('fused', 'odom'), default='fused',
                        help='pose the navigate servers follow: fused (a localization node per group: '
                             'encoders + gyro + floor fiducials, map frame; default) or odom '
                             '(encoder odometry only)')
    parser.add_argument('--record', metavar='BAG_DIR', default='',
                        help='record every topic to this rosbag2 (MCAP) directory')
    parser.add_argument('--dashboard', nargs='?', type=int, const=8080, default=None, metavar='PORT',
                        help='also serve the web dashboard on PORT (default 8080) and print its URL')
    parser.add_argument('--dashboard-host', default='127.0.0.1',
                        help='dashboard address (default 127.0.0.1; 0.0.0.0 = every interface)')
    parser.add_argument('--no-respawn', action='store_true',
                        help='do not restart a node that dies (default: restart it, with back-off)')
    parser.add_argument('--ready-timeout', type=float, default=60.0,
                        help='seconds to wait for every node (default 60)')
    parser.add_argument('--stop-grace', type=float, default=10.0, metavar='S',
                        help='seconds each node has to end after SIGINT before SIGTERM, then SIGKILL '
                             f'2 s later (default 10; the recorder {RECORDER_STOP_GRACE_S:g})')
    parser.add_argument('--role', choices=ROLES, default='all',
                        help='this machine\'s share of a split deployment: all (default: every node '
                             'here), robot (one robot: --robot NAME) or fleet (the fleet\'s nodes)')
    parser.add_argument('--robot', default='', metavar='NAME',
                        help='with --role robot: the robot this machine runs (a name of --robots N '
                             'or of the scenario)')


def robot_names(n: int) -> list[str]:
    return [f'robot{i + 1}' for i in range(n)]


def groups(names: list[str], size: int) -> list[list[str]]:
    return [names[i:i + size] for i in range(0, len(names), size)]


def _ros_list(values) -> str:
    return '[' + ', '.join(str(v) for v in values) + ']'


def pose_topic(args) -> str:
    """The pose topic (in each robot's namespace) the navigate servers and the fleet follow."""
    return 'localization/pose' if getattr(args, 'localization', 'odom') == 'fused' else 'odom'


def build_children(names, poses, args, map_path: str = '', cell_size_m: float = 0.5,
                   state_dir: str = '', role: str = 'all'):
    """ChildSpecs: (bridge, navigate server[, localization]) per group, then the fleet planner.
    With ``state_dir`` the bridges and localization nodes keep their state files there.

    ``role`` (a split deployment, see :func:`run`): 'robot' gives only the robots' nodes of
    ``names`` (one robot: its nodes are named after it, unique across machines), 'fleet' only the
    fleet planner, the task dispatcher and the contact watch of every robot in ``names``; neither
    has the dock coordinator (docking needs both robots in one simulator)."""
    from omnifleet_core.tracking import closed_loop_drive_options, drive_compensation_options
    from omnifleet_ros.params import drive_arguments
    from omnifleet_ros.supervisor import ChildSpec
    size = args.group_size or 25
    specs = []
    # What the host's controllers compensate: through --sim-serial the firmware's PID closes the wheel
    # loop (the robot's identified closed loop); the mock bridge's plant is driven open loop.
    drive = (closed_loop_drive_options() if getattr(args, 'sim_serial', False)
             else drive_compensation_options(args.noise))
    robots_here = role != 'fleet'
    if getattr(args, 'sim_serial', False) and robots_here:
        from omnifleet_ros.sim_serial import serial_robot_children
        specs += serial_robot_children(names, poses, args, map_path, cell_size_m,
                                       names[0] if role == 'robot' else '')
    for g, members in enumerate(groups(names, size) if robots_here else []):
        if role == 'robot':
            g = members[0]          # node names mock_bridge_robot1, ...: one robot per machine
        flat = [c for name in members for c in poses[name]]
        tag = members[0] if len(members) == 1 else f'{members[0]}-{members[-1]}'
        if not getattr(args, 'sim_serial', False):
            specs.append(ChildSpec(
                f'mock_bridge[{tag}]',
                [sys.executable, '-m', 'omnifleet_ros.mock_bridge', '--ros-args',
                 '-r', f'__node:=mock_bridge_{g}', '-p', f'robots:={_ros_list(members)}',
                 '-p', f'initial_poses:={_ros_list(float(c) for c in flat)}',
                 '-p', f'noise_profile:={args.noise}',
                 '-p', f'seed:={args.seed + (g if isinstance(g, int) else 0)}',
                 '-p', f'publish_rate_hz:={float(getattr(args, "bridge_rate", 50.0))}',
                 '-p', f'odom_rate_hz:={float(getattr(args, "odom_rate", 0.0))}']
                + (['-p', f'state_file:={state_dir}/mock_bridge_{g}.json'] if state_dir else [])
                + (['-p', f'map:={map_path}', '-p', f'cell_size_m:={float(cell_size_m)}']
                   if map_path else []),
                f'simulated robots {", ".join(members)}'))
        nav = [sys.executable, '-m', 'omnifleet_ros.navigate_server', '--ros-args',
               '-r', f'__node:=navigate_server_{g}', '-p', f'robots:={_ros_list(members)}']
        nav += drive_arguments(drive, 'drive_')
        if getattr(args, 'localization', 'odom') == 'fused':
            specs.append(ChildSpec(
                f'localization[{tag}]',
                [sys.executable, '-m', 'omnifleet_ros.localization_node', '--ros-args',
                 '-r', f'__node:=localization_{g}', '-p', f'robots:={_ros_list(members)}',
                 '-p', f'initial_poses:={_ros_list(float(c) for c in flat)}']
                + (['-p', f'state_file:={state_dir}/localization_{g}.json'] if state_dir else []),
                f'fused pose of {", ".join(members)}'))
            nav += ['-p', 'pose_topic:=localization/pose']
        if args.controller:
            nav += ['-p', f'default_controller:={args.controller}']
        specs.append(ChildSpec(f'navigate_server[{tag}]', nav,
                               f'navigate_waypoints for {", ".join(members)}'))
    if role == 'robot':
        return specs
    if not getattr(args, 'no_fleet', False):
        fleet = [sys.executable, '-m', 'omnifleet_ros.fleet_planner', '--ros-args',
                 '-p', f'robots:={_ros_list(names)}', '-p', f'pose_topic:={pose_topic(args)}',
                 '-p', f'cell_size_m:={float(cell_size_m)}']
        if map_path:
            fleet += ['-p', f'map:={map_path}']
        specs.append(ChildSpec('fleet_planner', fleet, f'/fleet/move for {len(names)} robot(s)'))
    if not getattr(args, 'no_fleet', False) and not getattr(args, 'no_tasks', False):
        tasks = [sys.executable, '-m', 'omnifleet_ros.task_dispatcher', '--ros-args',
                 '-p', f'robots:={_ros_list(names)}', '-p', f'pose_topic:={pose_topic(args)}',
                 '-p', f'cell_size_m:={float(cell_size_m)}']
        if map_path:
            tasks += ['-p', f'map:={map_path}']
        specs.append(ChildSpec('task_dispatcher', tasks, '/fleet/task: the task queue'))
    if role == 'fleet':
        # The robots' simulators are on other machines, one robot each: contacts between robots
        # are seen here on their ground truth (reported, not stopped); docking stays with --role all.
        specs.append(ChildSpec('contact_watch',
                               [sys.executable, '-m', 'omnifleet_ros.contact_watch', '--ros-args',
                                '-p', f'robots:={_ros_list(names)}'],
                               f'robot-robot contacts on the ground truth of {len(names)} robot(s)'))
        return specs
    if getattr(args, 'no_docking', False):
        return specs
    # The coordinator watches the robots' 50 Hz odometry and wheel states from the start only in a
    # small fleet; in a larger one it follows a robot from its first dock on (a few seconds of
    # discovery then), which keeps those streams off the wire for robots that never dock.
    watched = names if len(names) <= DOCK_WATCH_MAX_ROBOTS else []
    # The pair's bridge pre-compensates the wheels' dead zone; the pair's tracker (in the navigate
    # server) has the drive's lag.
    dock = [sys.executable, '-m', 'omnifleet_ros.dock_coordinator', '--ros-args',
            *drive_arguments({'pwm_dead_zone': drive['pwm_dead_zone']})]
    if watched:
        dock += ['-p', f'robots:={_ros_list(watched)}']
    if not getattr(args, 'no_fleet', False):
        dock += ['-p', 'require_fleet:=true']        # it claims the robots it docks from the fleet
    if getattr(args, 'localization', 'odom') == 'fused':
        dock += ['-p', 'pose_topic:=localization/pose']      # staging in the map frame
    specs.append(ChildSpec('dock_coordinator', dock, '/fleet/dock and /fleet/undock'))
    return specs


@dataclass(frozen=True)
class Readiness:
    """What a launch (or one role of a split deployment) waits for before it says ready.

    ``names``: the robots; ``followed``: the pose topic the navigate servers and the fleet follow
    ('odom' or 'localization/pose'); ``fleet``: the fleet planner's /fleet/move (and with ``tasks``
    the dispatcher's /fleet/task) and its pose of every robot; ``dock``: the /fleet/dock server (a
    split role has none);
    ``recorded``: topics the recorder must have subscribed (``launch --record``: the bag holds
    them from the ready line on); ``probe``: the probe node's name (unique per machine)."""

    names: tuple[str, ...]
    followed: str = 'odom'
    fleet: bool = False
    tasks: bool = True
    dock: bool = True
    recorded: tuple[str, ...] = ()
    probe: str = 'omnifleet_launch_probe'


def readiness(args, names: list[str], role: str) -> Readiness:
    """The readiness of this launch's ``role`` for ``names``."""
    followed = pose_topic(args)
    recorded: tuple[str, ...] = ()
    if args.record:
        per_robot = ['odom', followed, 'cmd_vel', 'ground_truth']
        recorded = tuple(sorted({f'/{n}/{t}' for n in names for t in per_robot}))
        if args.sim:
            from omnifleet_ros.collisions import TOPIC as COLLISIONS_TOPIC
            recorded += (COLLISIONS_TOPIC,)
    return Readiness(tuple(names), followed,
                     fleet=role == 'fleet' or (role == 'all' and not args.no_fleet),
                     tasks=not getattr(args, 'no_tasks', False),
                     dock=role == 'all' and not getattr(args, 'no_docking', False), recorded=recorded,
                     probe='omnifleet_launch_probe' if role == 'all'
                     else f'omnifleet_launch_probe_{args.robot or "fleet"}')


def wait_for_robots_over_dds(spec: Readiness, timeout_s: float,
                             stopped: Callable[[], bool] = lambda: False) -> list[str]:
    """Wait until every robot's action server is visible, its odometry and followed pose topic
    publish, the servers of ``spec`` are visible, its navigate server (and with ``spec.fleet`` the
    fleet planner) says on /diagnostics that it holds a pose, and the recorder subscribes to each
    of ``spec.recorded``; returns what is missing. A goal sent once the launcher says ready then
    finds every robot with a pose where it is judged: seeing the pose topic here proves only that
    it is published, not that those nodes hear it. Raises StopRequested once ``stopped()`` is true."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from omnifleet_interfaces.action import Dock, ExecuteTask, FleetMove, NavigateWaypoints
    from omnifleet_ros import qos
    from omnifleet_ros.diagnostics import ERROR, TOPIC as DIAGNOSTICS_TOPIC, level_value
    from omnifleet_ros.supervisor import StopRequested
    from rclpy.action import ActionClient
    from rclpy.signals import SignalHandlerOptions

    names = spec.names
    # The launcher handles SIGINT/SIGTERM itself: rclpy must not replace its handlers.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(spec.probe)
    try:
        topics = sorted({'odom', spec.followed})
        seen: set[tuple[str, str]] = set()
        # (robot, node kind) whose status on /diagnostics shows a pose: a pose_age_s that is not
        # 'never' and no stale pose (level ERROR) for the navigate server.
        posed: set[tuple[str, str]] = set()

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for s in msg.status:
                kind = s.name.split('/', 1)[-1].split(':', 1)[0]
                age = next((kv.value for kv in s.values if kv.key == 'pose_age_s'), 'never')
                if s.hardware_id in names and age != 'never' and (
                        kind == 'fleet_planner' or level_value(s.level) < level_value(ERROR)):
                    posed.add((s.hardware_id, kind))

        def unrecorded() -> list[str]:
            return [f'{t} in the bag' for t in spec.recorded
                    if 'recorder' not in {i.node_name for i in node.get_subscriptions_info_by_topic(t)}]

        qos.subscription(node, DiagnosticArray, DIAGNOSTICS_TOPIC, 'diagnostics', 'view',
                         on_diagnostics)
        holders = ['navigate_server'] + (['fleet_planner'] if spec.fleet else [])
        # One message of each stream proves it publishes: taken as bytes, and the stream's
        # subscription is dropped once seen (100 robots' 50 Hz odometry taken one by one kept
        # this probe from seeing 96 of them in 240 s at load 12-19).
        streams = {}
        done = []

        def on_stream(_data, key) -> None:
            if key not in seen:
                seen.add(key)
                done.append(streams.pop(key))
        for name in names:
            for topic in topics:
                streams[(name, topic)] = qos.subscription(
                    node, Odometry, f'/{name}/{topic}', qos.key_of(f'/{name}/{topic}') or 'pose',
                    'ready', lambda data, key=(name, topic): on_stream(data, key), raw=True)
        clients = {n: ActionClient(node, NavigateWaypoints, f'/{n}/navigate_waypoints') for n in names}
        servers = {}
        if spec.fleet:
            servers['/fleet/move'] = ActionClient(node, FleetMove, '/fleet/move')
            if spec.tasks:
                servers['/fleet/task'] = ActionClient(node, ExecuteTask, '/fleet/task')
        if spec.dock:
            servers['/fleet/dock'] = ActionClient(node, Dock, '/fleet/dock')
        deadline = time.monotonic() + timeout_s
        judged = -math.inf
        while time.monotonic() < deadline:
            if stopped():
                raise StopRequested('waiting for the robots over DDS')
            rclpy.spin_once(node, timeout_sec=0.1)
            while done:
                node.destroy_subscription(done.pop())
            if time.monotonic() - judged < 0.1:      # what is missing: at most ten times a second
                continue
            judged = time.monotonic()
            missing = [f'/{n}/{t}' for n in names for t in topics if (n, t) not in seen]
            missing += [f'/{n}/navigate_waypoints' for n in names if not clients[n].server_is_ready()]
            missing += [f'a pose for {n} in the {k}' for n in names for k in holders
                        if (n, k) not in posed]
            missing += [name for name, client in servers.items() if not client.server_is_ready()]
            if not missing:
                missing = unrecorded()            # the graph is asked only once the rest is here
            if not missing:
                return []
        return missing
    finally:
        node.destroy_node()
        rclpy.shutdown()


def role_problem(args, names: list[str]) -> str:
    """Why ``--role`` / ``--robot`` do not fit together or with the layout's ``names`` ('' if they do)."""
    role, robot = getattr(args, 'role', 'all'), getattr(args, 'robot', '')
    if role == 'robot':
        if not robot:
            return f'--robot: --role robot needs the robot this machine runs (one of {", ".join(names)})'
        if robot not in names:
            return (f'--robot: unknown robot {robot!r}; the layout ({"--scenario" if args.scenario else "--robots"}) '
                    f'has {", ".join(names)}')
        if args.dashboard is not None:
            return '--dashboard: served by --role fleet (or all), not by a robot'
    elif robot:
        return f'--robot: only with --role robot (got --role {role})'
    if role == 'fleet' and args.no_fleet:
        return '--no-fleet: --role fleet is the fleet (use --role robot for the robots alone)'
    return ''


def run(args) -> int:
    from omnifleet_core.fleet import ScenarioError, default_scenario, load_fleet_scenario
    from omnifleet_ros.supervisor import RestartPolicy, StopRequested, Supervisor
    if not math.isfinite(args.bridge_rate) or args.bridge_rate <= 0:
        print('--bridge-rate: must be > 0 Hz', file=sys.stderr)
        return 2
    odom_rate = getattr(args, 'odom_rate', 0.0)
    if not math.isfinite(odom_rate) or not 0 <= odom_rate <= args.bridge_rate:
        print(f'--odom-rate: must be in (0, {args.bridge_rate:g}] Hz (--bridge-rate), or 0 for '
              f'--bridge-rate', file=sys.stderr)
        return 2
    if not math.isfinite(args.stop_grace) or args.stop_grace < 0:
        print('--stop-grace: must be a finite number >= 0 s', file=sys.stderr)
        return 2
    if args.dashboard is not None and not 0 < args.dashboard < 65536:
        print(f'--dashboard: port must be in 1..65535, got {args.dashboard}', file=sys.stderr)
        return 2
    try:
        scenario = (load_fleet_scenario(args.scenario) if args.scenario
                    else default_scenario(args.robots))
    except ScenarioError as exc:
        print(f'{"--scenario" if args.scenario else "--robots"}: {exc}', file=sys.stderr)
        return 2
    names = scenario.robot_names()
    poses = {n: (p.x, p.y, p.theta) for n, p in scenario.robots.items()}
    role = getattr(args, 'role', 'all')
    problem = role_problem(args, names)
    if problem:
        print(problem, file=sys.stderr)
        return 2
    here = [args.robot] if role == 'robot' else names      # the robots whose nodes run here
    if role == 'robot':
        # Each robot's simulator its own seed (its place in the layout), as if on its own machine.
        args = argparse.Namespace(**{**vars(args), 'seed': args.seed + names.index(args.robot)})
    sup = Supervisor(policy=RestartPolicy(respawn=not args.no_respawn))
    # The state files in memory where there is a tmpfs (a write costs 0.17 ms of CPU there, 0.42 ms
    # on this machine's /tmp disk), written at every simulator tick.
    shm = '/dev/shm' if os.path.isdir('/dev/shm') and os.access('/dev/shm', os.W_OK) else None
    state_dir = tempfile.mkdtemp(prefix='omnifleet-launch-state-', dir=shm)
    # The handler only appends (no lock: an Event.set() here deadlocks the main thread when the
    # signal lands while that thread holds the Event's lock inside Event.wait()); the waits of the
    # start-up and the main loop check the list.
    signals: list[int] = []

    def on_signal(signum, _frame):
        signals.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    # Started by a test or a benchmark (omnifleet_ros.testing.Process): stop as on SIGTERM once the
    # process that started it is gone, which killed by SIGKILL or crashed cannot stop it (a fleet
    # of 100 robots ran on for 40 minutes after its benchmark died). A launcher started otherwise
    # (a shell, nohup, systemd) runs on.
    from omnifleet_ros.testing import MARKER
    parent = os.getppid() if MARKER in os.environ else None

    def stopped() -> bool:
        if parent is not None and not signals and os.getppid() != parent:
            sup.say(f'[launch] the process that started this launcher (pid {parent}) is gone: '
                    f'stopping')
            signals.append(signal.SIGTERM)
        return bool(signals)

    try:
        code = _supervise(args, sup, scenario, names, poses, here, role, state_dir, stopped)
        if code is None:
            sup.say(f'[launch] stopping: {sup.collisions} collision(s) in simulation')
            code = 0
    except StopRequested as exc:
        sup.say(f'[launch] stopping during the start-up ({signal.Signals(signals[0]).name}; {exc})')
        code = 128 + signals[0]
    except (RuntimeError, TimeoutError, ValueError) as exc:
        sup.say(f'[launch] error: {exc}')
        code = 1
    finally:
        problems = sup.stop_all(grace_s=args.stop_grace, hurried=lambda: len(signals) > 1)
        shutil.rmtree(state_dir, ignore_errors=True)
    recorder = next((c for c in sup.children if c.spec.name == 'recorder'), None)
    if recorder is not None and recorder.ready.is_set() and not (
            Path(args.record) / 'metadata.yaml').exists():
        problems.append(f'the bag {args.record} has no metadata.yaml (not closed)')
    if problems:
        sup.say(f'[launch] stopped, not clean: {"; ".join(problems)}')
        return code if code == 1 else EXIT_UNCLEAN_STOP
    if code != 1:
        sup.say('[launch] stopped: every node ended on SIGINT with code 0')
    return code


def _supervise(args, sup, scenario, names, poses, here, role, state_dir,
               stopped: Callable[[], bool]) -> int | None:
    """Start the children, wait until they are ready, then supervise them until ``stopped()``
    (None) or every child is down (1); 1 also when the robots are not all seen over DDS."""
    from omnifleet_ros.supervisor import ChildSpec
    for spec in build_children(here, poses, args, str(scenario.map_path), scenario.cell_size_m,
                               state_dir, role=role):
        sup.start(spec)
    if args.record:
        # Every topic (robots, fleet map and plans, docking, localization): an empty list. Closing
        # a long bag takes time (its index and metadata): a longer grace.
        sup.start(ChildSpec('recorder', [sys.executable, '-m', 'omnifleet_ros.recorder',
                                         '--ros-args', '-p', f'output:={args.record}'],
                            f'rosbag2 MCAP of every topic to {args.record}',
                            stop_grace_s=max(RECORDER_STOP_GRACE_S, args.stop_grace),
                            lost_if_killed=f'the bag {args.record} is not closed (no index, no '
                                           'metadata.yaml: readers cannot open it)'))
    token = ''
    if args.dashboard is not None:
        from omnifleet_ros.dashboard_http import LOOPBACK_HOSTS
        if args.dashboard_host not in LOOPBACK_HOSTS:      # beyond loopback: a token
            token = secrets.token_urlsafe(18)
        sup.start(ChildSpec('dashboard', [sys.executable, '-m', 'omnifleet_ros.dashboard',
                                          '--ros-args', '-p', f'port:={args.dashboard}',
                                          '-p', f'host:={args.dashboard_host}',
                                          *(['-p', f'token:={token}'] if token else []),
                                          '-p', f'pose_topic:={pose_topic(args)}',
                                          # goals through the fleet, else checked on the map
                                          '-p', f'fleet:={str(not args.no_fleet).lower()}',
                                          '-p', f'map:={scenario.map_path}',
                                          '-p', f'cell_size_m:={float(scenario.cell_size_m)}'],
                            'web dashboard'))
    sup.wait_ready(args.ready_timeout, stopped)
    missing = wait_for_robots_over_dds(readiness(args, here, role), args.ready_timeout, stopped)
    if missing:
        sup.say(f'[launch] error: not visible over DDS after {args.ready_timeout} s: '
                f'{", ".join(missing)}')
        return 1
    if args.dashboard is not None:
        host = 'localhost' if args.dashboard_host == '127.0.0.1' else args.dashboard_host
        sup.say(f'[launch] dashboard: http://{host}:{args.dashboard}/'
                + (f'?token={token}' if token else ''))
    fleet = '' if args.no_fleet else f', fleet planner /fleet/move on {scenario.map_path.name}'
    sup.arm()
    domain = f'(ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})'
    if role == 'robot':
        sup.say(f'[launch] ready: role robot {args.robot}: its simulated plant and '
                f'/{args.robot}/navigate_waypoints, holding its pose {domain}')
    elif role == 'fleet':
        sup.say(f'[launch] ready: role fleet of {len(names)} robot(s): {", ".join(names)}, '
                f'fleet planner /fleet/move on {scenario.map_path.name}, each robot\'s '
                f'navigate server and pose seen over DDS {domain}')
    else:
        sup.say(f'[launch] ready: {len(names)} simulated robot(s): {", ".join(names)}{fleet} '
                f'{domain}')
    while not stopped():
        time.sleep(0.1)          # (a signal interrupts it; the handler cannot set an Event)
        if sup.all_down():
            sup.say('[launch] every child process has exited (and none is restarted)')
            return 1
    return None
