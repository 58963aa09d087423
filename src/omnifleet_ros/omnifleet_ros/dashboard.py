"""dashboard: a live web page of the fleet (map, robots, planned paths, coupled pairs, action states)
with buttons to send a robot to a clicked cell and to cancel that goal.

Serves http://<host>:<port>/ (default 127.0.0.1:8080, loopback only; host 0.0.0.0 opens it to the
robots' network, e.g. for a phone) from Python's standard-library HTTP server in a thread
(omnifleet_ros.dashboard_http); the page gets the state by server-sent events at ``update_rate_hz``.
Beyond loopback every request needs the access token (parameter ``token``, or a random one): the
URL printed at start carries it (``...?token=...``).

Discovered by topic type (every ``discovery_period_s``), so it needs no list of robots:
  /<robot>/<pose_topic>        nav_msgs/Odometry   a robot; /<robot>/odom while that is silent
                                                   (a docked pair's body /<a>_<b>/odom too)
  any nav_msgs/Path topic      a planned path (map frame), drawn in its robot's colour
  any .../_action/status       action_msgs/GoalStatusArray: each action's latest goal state
  /<robot>/latch_state         omnifleet_interfaces/LatchState (when the interface has it): pairs
  /fleet/robot_modes           omnifleet_interfaces/RobotModes: each robot's mode (who commands it)
  /fleet/tasks                 omnifleet_interfaces/TaskQueue: the task dispatcher's queue (each task's
                               state and robots; each robot's open task)
  /diagnostics                 diagnostic_msgs/DiagnosticArray: each robot's worst level (OK, WARN,
                               ERROR; STALE when a status is not refreshed for diagnostics_stale_s)
In: /map (nav_msgs/OccupancyGrid, transient local); without a map the page draws a plain grid of
``grid_cell_m`` cells around the robots.
Out (on the page's buttons): the fleet always decides. With a fleet (parameter ``fleet``, true by
default; the launcher sets it false with ``--no-fleet``) a goal goes only as a FleetMove on
/fleet/move (a docked pair by its pair name too), and while the fleet planner is down the dashboard
refuses it with that reason, never sending it to the robot directly. Without a fleet it is checked on
the map of parameter ``map`` (the FleetMove checks, then an A* path along the free cells around the
other robots; omnifleet_core.fleet.route) and sent as a NavigateWaypoints goal with the path's corners
as waypoints (heading: the robot's current one); without a map it is refused. "cancel" cancels the
dashboard's own goal for that robot.
Poses are map frame [m, rad]; the simulator's odom frame starts at the robot's map pose.
"""
from __future__ import annotations

import math
import queue
import re
import secrets
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path as FsPath

from action_msgs.msg import GoalStatus, GoalStatusArray
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from omnifleet_interfaces.action import FleetMove, NavigateWaypoints
from omnifleet_interfaces.msg import GoalRejection, RobotModes, TaskQueue, Waypoint
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionClient
from rclpy.node import Node

from omnifleet_core.fleet.requests import check_dashboard_command
from omnifleet_core.validation import require_parameters
from omnifleet_core.fleet.route import RouteError, single_robot_route
from omnifleet_core.planning import load_map
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_ros.conversions import odometry_to_pose, quaternion_to_yaw
from omnifleet_ros.dashboard_http import LOOPBACK_HOSTS, DashboardHttpServer
from omnifleet_ros.diagnostics import TOPIC as DIAGNOSTICS_TOPIC
from omnifleet_ros.diagnostics import worst_by_robot
from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.robot_modes import MODES_TOPIC, modes_from_msg
from omnifleet_ros import qos
from omnifleet_ros.qos import ACTION_QOS
from omnifleet_ros.task_dispatcher import TASKS_TOPIC

try:  # the docking interfaces; without them the dashboard shows no pairs
    from omnifleet_interfaces.msg import LatchState
except ImportError:  # pragma: no cover - depends on the interface package's version
    LatchState = None

FLEET_ACTION = '/fleet/move'
STATUS_NAMES = {GoalStatus.STATUS_UNKNOWN: 'unknown', GoalStatus.STATUS_ACCEPTED: 'accepted',
                GoalStatus.STATUS_EXECUTING: 'active', GoalStatus.STATUS_CANCELING: 'canceling',
                GoalStatus.STATUS_SUCCEEDED: 'succeeded', GoalStatus.STATUS_CANCELED: 'canceled',
                GoalStatus.STATUS_ABORTED: 'aborted'}
# Robot marker colours (sRGB): robotN gets PALETTE[N - 1] (cycling), other names a stable pick.
PALETTE = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b', '#e377c2', '#17becf',
           '#bcbd22', '#7f7f7f']
PAIR_COLOUR = '#455a64'
# Where the dashboard's numeric parameters are correct: (low, high, unit[, low excluded]).
PARAMETER_RANGES = {'port': (0, 65535, ''), 'update_rate_hz': (0.0, 50.0, 'Hz', True),
                    'grid_cell_m': (0.0, 10.0, 'm', True), 'stale_after_s': (0.0, 600.0, 's', True),
                    'discovery_period_s': (0.0, 60.0, 's', True)}
MAX_PATH_POINTS = 400
STATUS_SUFFIX = '/_action/status'


def web_directory() -> FsPath:
    """The page's files: the package's web/ folder, else share/omnifleet_ros/web of the install."""
    here = FsPath(__file__).resolve().parent / 'web'
    if (here / 'index.html').is_file():
        return here
    from ament_index_python.packages import get_package_share_directory
    return FsPath(get_package_share_directory('omnifleet_ros')) / 'web'


def occupancy_to_text(data, width: int, height: int) -> str:
    """Row-major cells from the grid origin: '#' occupied (>= 50), '.' free, '?' unknown (< 0)."""
    if len(data) != width * height:
        raise ValueError(f'map data: {len(data)} cells, expected width*height = {width * height}')
    return ''.join('?' if v < 0 else ('#' if v >= 50 else '.') for v in data)


def robot_colour(name: str) -> str:
    """The marker colour of a robot, the same in every run: by its number, else by its name."""
    match = re.fullmatch(r'[A-Za-z]+(\d+)', name)
    index = int(match.group(1)) - 1 if match else zlib.crc32(name.encode())
    return PALETTE[index % len(PALETTE)]


def robot_of(topic: str) -> str:
    """'/robot1/plan' -> 'robot1'; '' for a topic outside a robot namespace ('/fleet/...' too)."""
    parts = topic.strip('/').split('/')
    return parts[0] if len(parts) >= 2 and parts[0] != 'fleet' else ''


@dataclass
class RobotView:
    name: str
    colour: str
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    last_seen: float = -math.inf    # monotonic time of the last pose [s]
    primary_seen: float = -math.inf  # ... of the last pose on pose_topic (not the odom fallback)


@dataclass
class ActionView:
    """The latest goal of one action server, as its status topic tells."""
    status: str = 'idle'
    goal_id: str = ''
    active: int = 0
    since: float = 0.0              # monotonic time the status was first seen [s]


@dataclass
class DashboardGoal:
    """The goal the dashboard sent for one robot."""
    robot: str
    action: str
    target: tuple[float, float]
    fingerprint: str
    state: str = 'sending'          # sending, active, rejected, succeeded, aborted, canceled, canceling
    message: str = ''
    handle: object = None
    sent: float = field(default_factory=time.monotonic)


@dataclass
class _Command:
    kind: str
    body: dict
    done: threading.Event = field(default_factory=threading.Event)
    ok: bool = False
    message: str = ''


class Dashboard(Node):
    def __init__(self):
        super().__init__('dashboard')

        def param(name, default, text):
            return self.declare_parameter(name, default, ParameterDescriptor(description=text)).value
        host = param('host', '127.0.0.1', 'address to listen on (0.0.0.0 = every interface)')
        token = param('token', '', 'access token every request must carry; empty = none on '
                      'loopback, a random one printed at start on any other address')
        if not token and host not in LOOPBACK_HOSTS:
            token = secrets.token_urlsafe(18)
        port = param('port', 8080, 'TCP port of the page (0 = any free port)')
        self.pose_topic = param('pose_topic', 'odom',
                                'robot pose topic under each robot namespace (nav_msgs/Odometry, '
                                'map frame), e.g. localization/pose; odom is the fallback')
        rate = param('update_rate_hz', 8.0, 'state updates to the page per second [Hz]')
        self.grid_cell_m = param('grid_cell_m', 0.5, 'cell size of the plain grid without a map [m]')
        self.max_speed_mps = param('max_speed_mps', 0.2, 'speed of NavigateWaypoints goals [m/s]')
        self.stale_after_s = param('stale_after_s', 2.0, 'a robot with no pose this long is stale [s]')
        discovery_s = param('discovery_period_s', 1.0, 'how often to look for new topics [s]')
        require_parameters({'port': port, 'update_rate_hz': rate, 'grid_cell_m': self.grid_cell_m,
                            'stale_after_s': self.stale_after_s, 'discovery_period_s': discovery_s},
                           PARAMETER_RANGES)
        self.fleet = param('fleet', True, 'a fleet planner decides every goal (/fleet/move); false '
                           '= no fleet: goals are checked and routed on the map parameter')
        map_path = param('map', '', 'without a fleet: the map goals are checked and routed on '
                         '(MovingAI .map or Nav2 .yaml)')
        cell = param('cell_size_m', 0.5, 'cell size of a .map [m]')
        self.diagnostics_stale_s = param('diagnostics_stale_s', 3.0,
                                         'a diagnostic status not refreshed this long is STALE [s]')
        if not (self.grid_cell_m > 0 and math.isfinite(self.grid_cell_m)):
            raise ValueError(f'grid_cell_m: must be > 0, got {self.grid_cell_m}')
        if not (0 < self.max_speed_mps <= 1.0):
            raise ValueError(f'max_speed_mps: must be in (0, 1], got {self.max_speed_mps}')
        if not discovery_s > 0:
            raise ValueError(f'discovery_period_s: must be > 0, got {discovery_s}')

        # Without a fleet: the cells a robot fits in, for the dashboard's own map check.
        self.fits = (load_map(map_path, cell_size_m=cell).inflated(DEFAULT_ROBOT.footprint_radius_m)
                     if map_path and not self.fleet else None)
        self.robots: dict[str, RobotView] = {}
        self.paths: dict[str, list[tuple[float, float]]] = {}
        self.actions: dict[str, ActionView] = {}
        self.latches: dict[str, tuple[str, bool]] = {}        # robot -> (peer, engaged)
        self.goals: dict[str, DashboardGoal] = {}
        self.fleet_feedback: dict[str, str] = {}              # robot -> fleet state text
        self.rejections: dict[str, str] = {}                  # goal fingerprint -> reason
        self._subscribed: set[str] = set()
        self._action_clients: dict[str, ActionClient] = {}
        self._commands: queue.Queue[_Command] = queue.Queue()
        self._map: dict | None = None
        self._map_version = 0
        self._snapshot: dict = {}
        self.diagnostics: dict[str, tuple[float, object]] = {}  # status name -> (arrival, status)

        qos.subscription(self, OccupancyGrid, '/map', 'map', 'view', self._on_map)
        self.modes: dict = {}                                 # robot -> RobotMode (the fleet's)
        qos.subscription(self, RobotModes, MODES_TOPIC, 'robot_modes', 'view',
                         lambda msg: setattr(self, 'modes', modes_from_msg(msg)))
        qos.subscription(self, DiagnosticArray, DIAGNOSTICS_TOPIC, 'diagnostics', 'view',
                         self._on_diagnostics)
        self.task_queue = None                                # the last TaskQueue (/fleet/tasks)
        qos.subscription(self, TaskQueue, TASKS_TOPIC, 'tasks', 'view',
                         lambda msg: setattr(self, 'task_queue', msg))
        self._fleet_client = self._client(FleetMove, FLEET_ACTION)
        self._rejection_topic(FLEET_ACTION)
        self._discover()
        self._refresh()
        self.server = DashboardHttpServer(host, port, web_directory(), lambda: self._snapshot,
                                          self._map_data, self._submit, rate,
                                          check=self._check_command, token=token)
        self.server.start()
        self.create_timer(discovery_s, self._discover)
        self.create_timer(1.0 / max(rate, 10.0), self._tick)
        shown = 'localhost' if host in LOOPBACK_HOSTS else host
        self.url = f'http://{shown}:{self.server.port}/' + (f'?token={token}' if token else '')
        print(f'dashboard: serving {self.url}', flush=True)

    # ----- discovery and subscriptions ------------------------------------------------------------
    def _discover(self) -> None:
        new_robots = []
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscribed or self.count_publishers(topic) == 0:
                continue   # only what someone publishes (our own action clients subscribe too)
            if 'nav_msgs/msg/Odometry' in types:
                name, _, rest = topic.strip('/').partition('/')
                if rest in (self.pose_topic, 'odom') and name and name != 'fleet':
                    new_robots.append((name, topic, rest == self.pose_topic))
            elif 'nav_msgs/msg/Path' in types and qos.key_of(topic) == 'plan':
                self._subscribed.add(topic)
                qos.subscription(self, Path, topic, 'plan', 'view',
                                 lambda m, t=topic: self._on_path(t, m))
            elif ('action_msgs/msg/GoalStatusArray' in types and topic.endswith(STATUS_SUFFIX)
                  and qos.key_of(topic) in ('navigate_status', 'fleet_status')):
                self._subscribed.add(topic)
                action = topic[:-len(STATUS_SUFFIX)]
                self.actions.setdefault(action, ActionView())
                qos.subscription(self, GoalStatusArray, topic, qos.key_of(topic), 'view',
                                 lambda m, a=action: self._on_status(a, m))
            elif (LatchState is not None and 'omnifleet_interfaces/msg/LatchState' in types
                  and qos.key_of(topic) == 'latch_state'):
                name = robot_of(topic)
                if name:
                    self._subscribed.add(topic)
                    qos.subscription(self, LatchState, topic, 'latch_state', 'view',
                                     lambda m, n=name: self._on_latch(n, m))
        for name, topic, primary in sorted(new_robots):
            self._subscribed.add(topic)
            if name not in self.robots:
                self.robots[name] = RobotView(name, robot_colour(name))
            qos.subscription(self, Odometry, topic, qos.pose_key(topic), 'view',
                             lambda m, n=name, p=primary: self._on_pose(n, m, p))
            self.get_logger().info(f'robot {name} on {topic}')

    def _client(self, action_type, name: str) -> ActionClient:
        if name not in self._action_clients:
            self._action_clients[name] = ActionClient(self, action_type, name, **ACTION_QOS)
        return self._action_clients[name]

    def _rejection_topic(self, action: str) -> None:
        topic = f'{action}/rejections'
        if topic not in self._subscribed:
            self._subscribed.add(topic)
            qos.subscription(self, GoalRejection, topic, qos.rejections_key(action), 'client',
                             self._on_rejection)

    # ----- callbacks ------------------------------------------------------------------------------
    def _on_map(self, msg: OccupancyGrid) -> None:
        info = msg.info
        try:
            cells = occupancy_to_text(msg.data, info.width, info.height)
        except ValueError as exc:
            self.get_logger().warning(f'/map ignored: {exc}')
            return
        self._map_version += 1
        self._map = {'version': self._map_version, 'frame': msg.header.frame_id,
                     'resolution': float(info.resolution), 'width': int(info.width),
                     'height': int(info.height),
                     'origin': [info.origin.position.x, info.origin.position.y,
                                quaternion_to_yaw(info.origin.orientation)],
                     'cells': cells}

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in msg.status:
            self.diagnostics[status.name] = (now, status)

    def _on_pose(self, name: str, msg: Odometry, primary: bool) -> None:
        """A pose from ``pose_topic`` (primary) or from ``odom``, used while the primary is silent."""
        robot = self.robots[name]
        now = time.monotonic()
        if primary:
            robot.primary_seen = now
        elif now - robot.primary_seen < self.stale_after_s:
            return
        pose = odometry_to_pose(msg)
        robot.x, robot.y, robot.theta = pose.x, pose.y, pose.theta
        robot.last_seen = now

    def _on_path(self, topic: str, msg: Path) -> None:
        points = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        step = max(1, math.ceil(len(points) / MAX_PATH_POINTS))
        kept = points[::step]
        if points and kept[-1] != points[-1]:
            kept.append(points[-1])
        self.paths[topic] = kept

    def _on_status(self, action: str, msg: GoalStatusArray) -> None:
        view = self.actions[action]
        if not msg.status_list:
            status, goal_id, active = 'idle', '', 0
        else:
            def accepted(s):
                return (s.goal_info.stamp.sec, s.goal_info.stamp.nanosec)
            latest = max(msg.status_list, key=accepted)
            status = STATUS_NAMES.get(latest.status, str(latest.status))
            goal_id = bytes(latest.goal_info.goal_id.uuid).hex()[:8]
            active = sum(s.status in (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING,
                                      GoalStatus.STATUS_CANCELING) for s in msg.status_list)
        if (status, goal_id) != (view.status, view.goal_id):
            view.since = time.monotonic()
        view.status, view.goal_id, view.active = status, goal_id, active

    def _on_latch(self, name: str, msg) -> None:
        self.latches[name] = (msg.peer, bool(msg.engaged))

    def _on_rejection(self, msg: GoalRejection) -> None:
        if len(self.rejections) > 200:
            self.rejections.clear()
        self.rejections[msg.goal_sha256] = msg.reason

    # ----- commands from the page (queued by the HTTP threads, run here in the executor) ----------
    def _check_command(self, kind: str, body: dict) -> str | None:
        """The reason a page command is malformed or out of range (HTTP 400), or None; run in the
        HTTP thread on copies of the robots and the map's box."""
        m = self._map
        box = None if m is None else (m['origin'][0], m['origin'][1], m['width'] * m['resolution'],
                                      m['height'] * m['resolution'])
        return check_dashboard_command(kind, body, tuple(self.robots), box)

    def _submit(self, kind: str, body: dict) -> tuple[bool, str]:
        command = _Command(kind, body)
        self._commands.put(command)
        if not command.done.wait(10.0):
            return False, f'{kind}: sent, no answer from the action server within 10 s'
        return command.ok, command.message

    def _run_command(self, command: _Command) -> None:
        def finish(ok: bool, message: str) -> None:
            command.ok, command.message = ok, message
            command.done.set()
        name = command.body.get('robot')
        if not isinstance(name, str) or name not in self.robots:
            finish(False, f'robot: unknown {name!r}; known: {", ".join(sorted(self.robots)) or "none"}')
            return
        if command.kind == 'cancel':
            self._cancel(name, finish)
            return
        try:
            x, y = float(command.body.get('x')), float(command.body.get('y'))
        except (TypeError, ValueError):
            finish(False, 'x, y: need numbers (map frame, metres)')
            return
        if not (math.isfinite(x) and math.isfinite(y)):
            finish(False, f'x, y: need finite numbers, got {x}, {y}')
            return
        self._send(name, x, y, finish)

    def pair_members(self, name: str) -> tuple[str, str] | None:
        """(a, b) when ``name`` is a docked pair's body ``a_b`` of two known robots."""
        parts = name.split('_')
        for i in range(1, len(parts)):
            a, b = '_'.join(parts[:i]), '_'.join(parts[i:])
            if a in self.robots and b in self.robots:
                return a, b
        return None

    def _send(self, name: str, x: float, y: float, finish) -> None:
        robot = self.robots[name]
        target = Waypoint(x=x, y=y, theta=float(robot.theta))
        if self.fleet:
            # The fleet decides (a docked pair too, by its pair name): never around it.
            action, client = FLEET_ACTION, self._fleet_client
            if not client.server_is_ready():
                finish(False, f'{name}: refused: the fleet planner ({FLEET_ACTION}) is not '
                              f'available, and goals go only through it (it checks them on the map '
                              f'and against the other robots); start it and send again')
                return
            goal = FleetMove.Goal(robots=[name], goals=[target])
        else:
            action = f'/{name}/navigate_waypoints'
            client = self._client(NavigateWaypoints, action)
            self._rejection_topic(action)
            if self.fits is None:
                finish(False, f'{name}: refused: no fleet and no map (parameter map) to check the '
                              f'goal against')
                return
            try:
                points = single_robot_route(self.fits, name, (robot.x, robot.y),
                                            (x, y, target.theta), self._occupied(name))
            except RouteError as exc:
                finish(False, f'{name}: refused: {exc}')
                return
            if not client.server_is_ready():
                finish(False, f'{name}: {action} is not available')
                return
            goal = NavigateWaypoints.Goal(
                waypoints=[Waypoint(x=float(px), y=float(py), theta=target.theta)
                           for px, py in points],
                max_speed_mps=float(self.max_speed_mps))
        old = self.goals.get(name)
        record = DashboardGoal(name, action, (x, y), goal_fingerprint(goal))
        self.goals[name] = record
        feedback = self._on_fleet_feedback if action == FLEET_ACTION else None
        future = client.send_goal_async(goal, feedback_callback=feedback)

        def on_response(fut) -> None:
            handle = fut.result() if fut.exception() is None else None
            if handle is None or not handle.accepted:
                record.state = 'rejected'
                record.message = self.rejections.get(record.fingerprint, '')
                finish(False, f'{action} rejected the goal' +
                       (f': {record.message}' if record.message else ''))
                return
            record.handle, record.state = handle, 'active'
            handle.get_result_async().add_done_callback(lambda f: self._on_result(record, f))
            finish(True, f'{name} -> ({x:.2f}, {y:.2f}) m via {action}')
        future.add_done_callback(on_response)
        if old is not None and old.state == 'active' and old.action != action and old.handle:
            old.handle.cancel_goal_async()      # the robot's previous dashboard goal on another server

    def _occupied(self, name: str) -> dict:
        """cell -> robot, of the other robots seen on the map (obstacles of a fleet-less route)."""
        out = {}
        for other, r in self.robots.items():
            if other != name and math.isfinite(r.last_seen) and self.pair_members(other) is None:
                try:
                    out[self.fits.world_to_cell(r.x, r.y)] = other
                except ValueError:
                    pass
        return out

    def _on_result(self, record: DashboardGoal, future) -> None:
        response = future.result()
        record.state = STATUS_NAMES.get(response.status, str(response.status))
        record.message = getattr(response.result, 'error_msg', '')

    def _on_fleet_feedback(self, msg) -> None:
        for progress in msg.feedback.robots:
            self.fleet_feedback[progress.name] = f'{progress.state} {100 * progress.progress:.0f} %'

    def _cancel(self, name: str, finish) -> None:
        record = self.goals.get(name)
        if record is None or record.handle is None or record.state not in ('active', 'canceling'):
            finish(False, f'{name}: the dashboard has no running goal for this robot')
            return
        record.state = 'canceling'

        def on_cancel(fut) -> None:
            response = fut.result() if fut.exception() is None else None
            if response is not None and response.goals_canceling:
                finish(True, f'{name}: cancel accepted by {record.action}')
            else:
                finish(False, f'{name}: {record.action} refused to cancel (the goal may have ended)')
        record.handle.cancel_goal_async().add_done_callback(on_cancel)

    # ----- the state the page shows -------------------------------------------------------------------
    def _tick(self) -> None:
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                break
            self._run_command(command)
        self._refresh()

    def _map_data(self) -> dict:
        return self._map or {'version': 0}

    def _refresh(self) -> None:
        now = time.monotonic()
        for record in self.goals.values():
            if record.state == 'rejected' and not record.message:
                record.message = self.rejections.get(record.fingerprint, '')
        health = worst_by_robot(self.diagnostics.values(), now, self.diagnostics_stale_s)
        tasks, task_of = tasks_view(self.task_queue)
        robots = []
        for name in sorted(self.robots):
            r = self.robots[name]
            action = self.actions.get(f'/{name}/navigate_waypoints')
            goal = self.goals.get(name)
            robots.append({
                'name': name, 'colour': r.colour, 'x': round(r.x, 4), 'y': round(r.y, 4),
                'theta': round(r.theta, 4), 'seen': math.isfinite(r.last_seen),
                'stale': now - r.last_seen > self.stale_after_s,
                'action': action.status if action else '',
                'fleet': self.fleet_feedback.get(name, ''),
                'mode': self.modes[name].mode.value if name in self.modes else '',
                'mode_text': self.modes[name].describe() if name in self.modes else '',
                'diagnostics': health.get(name),
                'task': task_of.get(name, ''),
                'goal': None if goal is None else {
                    'action': goal.action, 'state': goal.state, 'message': goal.message,
                    'x': goal.target[0], 'y': goal.target[1]},
            })
        pairs = []
        for name, (peer, engaged) in sorted(self.latches.items()):
            if engaged and peer and [peer, name] not in pairs:
                pairs.append([name, peer])
        for entry in robots:          # a pair body that publishes its pose is a coupled pair too
            members = self.pair_members(entry['name'])
            entry['pair'] = list(members) if members else None
            if members:
                entry['colour'] = PAIR_COLOUR
            if members and not entry['stale'] and entry['seen'] \
                    and list(members) not in pairs and list(members[::-1]) not in pairs:
                pairs.append(list(members))
        self._snapshot = {
            'time': time.time(), 'map_version': self._map_version, 'grid_cell_m': self.grid_cell_m,
            'fleet': self._fleet_client.server_is_ready(),
            'robots': robots, 'pairs': pairs, 'fleet_diagnostics': health.get(''), 'tasks': tasks,
            'paths': [{'topic': t, 'robot': robot_of(t), 'points': [[round(x, 3), round(y, 3)]
                                                                     for x, y in pts]}
                      for t, pts in sorted(self.paths.items()) if pts],
            'actions': [{'name': a, 'status': v.status, 'goal': v.goal_id, 'active': v.active,
                         'age_s': round(now - v.since, 1) if v.since else None}
                        for a, v in sorted(self.actions.items())],
        }

    def shutdown_hook(self) -> None:
        self.server.stop()


TASKS_SHOWN = 40


def tasks_view(msg) -> tuple[dict, dict]:
    """The page's view of a TaskQueue (None: no dispatcher heard): the counts, the open tasks in
    serving order and the last finished ones (at most TASKS_SHOWN in all), and robot -> its open task
    ('name: state')."""
    if msg is None:
        return {'heard': False, 'open': 0, 'delivered': 0, 'failed': 0, 'canceled': 0,
                'list': []}, {}
    finished = ('delivered', 'failed', 'canceled')
    task_of, shown = {}, []
    for t in msg.tasks:
        label = t.name or t.id[:8]
        if t.state not in finished:
            for r in t.robots:
                task_of.setdefault(r, f'{label}: {t.state}')
        if len(shown) < TASKS_SHOWN:
            shown.append({'name': label, 'state': t.state, 'robots': list(t.robots),
                          'pair': bool(t.needs_pair), 'priority': int(t.priority),
                          'age_s': round(t.age_s, 1), 'detail': t.detail})
    return {'heard': True, 'open': sum(t.state not in finished for t in msg.tasks),
            'delivered': int(msg.delivered), 'failed': int(msg.failed),
            'canceled': int(msg.canceled), 'list': shown}, task_of


def main(argv=None) -> int:
    return run_node(Dashboard, argv)


if __name__ == '__main__':
    raise SystemExit(main())
