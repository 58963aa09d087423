"""fleet_planner: plans, dispatches and supervises every robot of the fleet (a thin node over
:mod:`omnifleet_core.fleet`).

Serves ``/fleet/move`` (omnifleet_interfaces/action/FleetMove): validates the goal (a rejected goal's
reason goes to ``/fleet/move/rejections`` as omnifleet_interfaces/GoalRejection), plans all the goal's
robots together on the map (robots outside the goal are obstacles where they stand), and executes
the plan with the action dependency graph. Goals at any time: while robots move, a new FleetMove is
merged into the one running plan (omnifleet_core.fleet.merge: its robots planned around the moving
ones' remaining paths, nobody stopped); a FleetMove naming a moving robot takes it over, and the
earlier goal reports it CANCELED, 'ROBOT preempted by a newer fleet goal (fleet goal ID)', while its
other robots carry on. Each goal ends when its own robots are done. Each robot gets the sub-path
up to its next unmet dependency as a timed NavigateWaypoints goal on ``/<robot>/navigate_waypoints``,
extended (a newer goal preempts the running one) as the robots it waits for move on. Feedback
(5 Hz) gives each robot's state, progress and pose; the result gives error_code / error_msg and each robot's outcome and final
pose. A robot with no pose (or, during a goal, no navigate feedback while it does not move) for
``unresponsive_timeout_s`` (1.2 s) is reported unresponsive by name; the others are held, then re-planned around it; it rejoins when it
comes back. A navigate goal not answered (accepted or rejected) within ``answer_timeout_s`` (10 s;
for a request no server will answer, e.g. one sent to a server restarted before its reader matched)
is sent again, and a late acceptance of an earlier one is cancelled, so that only the newest goal
drives the robot. Over a lossy link a lost request or answer waits for a DDS heartbeat (every 3 s),
so an unanswered goal does not make a robot whose poses arrive unresponsive; the feedback stream
stalls the same way, so a robot that moves, or whose poses show it at the end of its goal, is not
judged on it, and after a feedback silence that
its poses outlived, feedback is judged again only once it flows (omnifleet_core.fleet.liveness): a
stalled stream does not make the robot flap. Each FleetMove has
a time limit, ``mission_time_factor`` (3) x its planned duration + ``mission_time_margin_s`` (30 s):
past it the goal is aborted, each robot not arrived failed with why (waiting for whom, its goal
unanswered, unresponsive, ...) and parked in one of the two cells its plan holds for it
(omnifleet_core.fleet.execution).
No stuck state: a navigate goal of the fleet that ends without its say is acted on: preempted by
another client, the robot fails with the reason (the fleet does not fight the other commander; the
others are re-planned around it); aborted, it is re-sent (up to max_goal_retries) and then fails;
aborted or rejected for want of a pose (POSE_STALE, or rejected while this node hears no pose of
the robot either: a paused bridge or localization), it is sent again once the robot's pose comes
back, and at the earliest POSE_RETRY_S (1 s) after it failed, without counting as a failure (a
localization lagging behind the odometry on a loaded machine sends poses that its navigate server
refuses at once: re-sent on each, the goal went back and forth 10 times a second for minutes in an
8-robot shift at load 22), and a silence past the timeout makes the robot unresponsive
(held, as above); a server that died or restarted mid-goal stops its feedback: unresponsive,
then re-sent once its server is visible again. A mission does not end while an unresponsive robot
is heard again (its verdict is about to clear).
Discovery: a planner just started or restarted (the robots run on; it takes their poses and servers
from their topics) has not yet seen every robot. A goal naming one it has not seen (its navigate
server visible, and its pose fresh SEEN_SETTLE_S = 1 s later, so that a server just started holds a
pose too) within discovery_wait_s (20 s) of its start is accepted and planned once it sees them, or
aborted ROBOT_UNRESPONSIVE naming them at that limit; until then the mission status on
/diagnostics says 'discovering: ROBOT ... not seen yet', and the log says 'every robot seen (its
pose and navigate server) T s after start' when discovery is complete.
Detection margin: the heartbeats are the robot's pose stream (its fleet copy, 10 Hz: the bridge's
odometry or the fused pose, omnifleet_ros.pose_stream) and, while it has a goal, its navigate
feedback (10 Hz); the verdict is taken at
every supervision tick (10 Hz) and sent in feedback at once, so a dead robot is reported at most
timeout + one tick (1.3 s) after its last message, which leaves 0.7 s of the 2 s goal for delays of
a busy machine. The poses are taken undeserialized and only when read, the newest at each tick with
the arrival time the middleware recorded (omnifleet_ros.pose_inbox.PolledSubscription: no executor
event per message), so that following 100 robots stays cheap and the supervision tick is not held up. Measured kill -> report
(test_fleet_ros): 1.21 s and 1.26 s at load averages 25 and 10.

Topics: ``/map`` (nav_msgs/OccupancyGrid, transient local), ``/<robot>/plan`` (nav_msgs/Path, map
frame, stamped with the planned times), ``/fleet/markers`` (visualization_msgs/MarkerArray); in:
``/<robot>/<pose_topic>/fleet`` (nav_msgs/Odometry, a map-aligned frame: the 10 Hz fleet copy of
the pose the navigate servers follow). ``/diagnostics`` (1 Hz, and at
once when a verdict changes): each robot's liveness (ERROR while unresponsive) and the mission.

Coupled pairs: ``/fleet/couplings`` (omnifleet_interfaces/Couplings, from dock_coordinator) names the
docked pairs. While latched, a pair is one agent of the fleet (AgentSpec with its members): goals name
it (``robot1_robot2``) and go to ``/<pair>/navigate_waypoints``, its pose is ``/<pair>/odom/fleet``, it is
planned on the cells it covers (omnifleet_core.fleet.pairs: its cell and the neighbours its members
reach), others keep out of them; a goal naming a latched member alone is rejected with the pair's
name. After the undock both members are single agents again.

Robot modes (omnifleet_core.fleet.modes; docs/commanders.md): this node holds every robot's mode and
owner and publishes them on ``/fleet/robot_modes`` (omnifleet_interfaces/RobotModes, transient local)
at every change. A FleetMove claims its robots (moving, owned by the fleet planner) and releases them
when it ends; a FleetMove naming a robot that another commander owns (docking, coupled, undocking)
is rejected with the mode as the reason. The dock coordinator claims and releases the robots it docks
through ``/fleet/claim`` (omnifleet_interfaces/ClaimRobots). The fleet's navigate goals carry
``commander: fleet_planner``, so that each navigate server accepts only its robot's owner.

Parameters: robots (string[]), map (path; empty = the default warehouse), cell_size_m,
pose_topic ('odom'), footprint_radius_m, algorithm, max_speed_mps, step_duration_s (0 = from the
speed), follow_plan_timing, arrive_radius_m, unresponsive_timeout_s, answer_timeout_s,
mission_time_factor, mission_time_margin_s, rejoin_wait_s, tick_rate_hz, discovery_wait_s.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from omnifleet_interfaces.action import FleetMove, NavigateWaypoints
from omnifleet_interfaces.msg import (Couplings, GoalRejection, RobotModes, RobotOutcome,
                                      RobotProgress, Waypoint)
from omnifleet_interfaces.srv import ClaimRobots
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from visualization_msgs.msg import Marker, MarkerArray

from omnifleet_core.docking import CoupledBody
from omnifleet_core.fleet import (AgentSpec, ExecutionParams, FleetExecution, Liveness, MissionError,
                                  check_move_request, grid_planner)
from omnifleet_core.fleet.requests import check_move_options
from omnifleet_core.fleet.liveness import NEVER_HEARD
from omnifleet_core.fleet.modes import DOCKER, FLEET, Mode, ModeBoard, ModeError
from omnifleet_core.fleet.pairs import FootprintPlanner, PairFootprint, covered, pair_cells, pair_fits
from omnifleet_core.fleet.zones import body_cells, dock_zone, intruders, swept_cells
from omnifleet_core.geometry import Pose2D
from omnifleet_core.planning import Algorithm
from omnifleet_core.planning.distance import load_compiled
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.validation import guarded, require_parameters
from omnifleet_ros.conversions import pose_to_waypoint, yaw_to_quaternion
from omnifleet_ros.diagnostics import ERROR, OK, WARN, Diagnostics, status
from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.params import declare_fleet_layout, describe
from omnifleet_ros.pose_inbox import PoseInbox
from omnifleet_ros.pose_stream import fleet_topic
from omnifleet_ros.robot_modes import (CLAIM_SERVICE, MODES_TOPIC, goal_id_hex,
                                       modes_msg)
from omnifleet_ros import qos
from omnifleet_ros.qos import ACTION_QOS

Result = FleetMove.Result
# Where the planner's other numeric parameters are correct, (low, high, unit[, low excluded]); the
# fleet layout's are checked in omnifleet_ros.params.
PARAMETER_RANGES = {'step_duration_s': (0.0, 60.0, 's'), 'arrive_radius_m': (0.0, 1.0, 'm', True),
                    'unresponsive_timeout_s': (0.0, 60.0, 's', True),
                    'rejoin_wait_s': (0.0, 600.0, 's'), 'tick_rate_hz': (1.0, 100.0, 'Hz'),
                    'discovery_wait_s': (0.0, 600.0, 's'), 'answer_timeout_s': (0.0, 60.0, 's', True),
                    'mission_time_factor': (1.0, 100.0, ''),
                    'mission_time_margin_s': (0.0, 3600.0, 's')}
POSE_STALE_S = 0.25     # a goal rejected while this node's newest pose is older: for want of a pose
POSE_RETRY_S = 1.0      # a goal failed for want of a pose is sent again no sooner than this [s]
SLOW_ANSWER_S = 1.0     # a navigate goal answered later is logged (with the delay)
# A robot counts as seen once its pose is fresh this long after its navigate server became visible
# [s]: a navigate server that has only just started rejects goals until it holds a pose itself.
SEEN_SETTLE_S = 1.0
NavResult = NavigateWaypoints.Result
_COLOURS = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
            (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5)]


@dataclass
class _Robot:
    spec: AgentSpec
    client: ActionClient
    liveness: Liveness
    inbox: PoseInbox | None = None  # the newest pose (polled subscription, decoded when read)
    path_pub: object = None
    handle: object = None           # goal handle of the last accepted navigate goal
    sent: int = 0                   # navigate goals sent (the last one's token)
    arrived_pose: Pose2D | None = None   # the navigate server's final pose of the last success
    reported: str = ''              # last liveness verdict logged
    body: CoupledBody | None = None   # a coupled pair: its members' offsets
    members: tuple = ()             # a coupled pair: its members' _Robot entries (a, b)
    subscription: object = None
    awaiting_since: float = 0.0     # its goal failed for want of a pose at this time (0: it did not)

    @property
    def pose(self) -> Pose2D | None:
        pose = self.inbox.pose if self.inbox is not None else None
        if pose is None and self.members:
            # A pair whose own pose stream is not discovered yet (it was created at the latch):
            # the pose its members' poses imply.
            a, b = self.members[0].pose, self.members[1].pose
            if a is not None and b is not None:
                return self.body.pair_pose(a, b)
        return pose


@dataclass
class _Mission:
    goal_handle: object
    execution: FleetExecution
    names: list[str]
    future: Future = field(default_factory=Future)
    index: dict = field(default_factory=dict)   # robot name -> agent index
    started: float = 0.0
    ticks: int = 0
    goal_id: str = ''                           # the FleetMove's goal id (its robots' modes)
    claimed: list = field(default_factory=list)  # the robots it claimed (moving)
    cancel_sent: bool = False

    def current(self) -> list[str]:
        """Its robots that still serve it (a newer goal may have taken some over)."""
        return [n for n in self.names if self.execution.agents[self.index[n]].tag == self.goal_id]


class FleetPlanner(Node):
    def __init__(self):
        super().__init__('fleet_planner')
        layout = declare_fleet_layout(self)
        names, pose_topic, self.footprint_m = layout.names, layout.pose_topic, layout.footprint_m
        self.default_algorithm = self.declare_parameter(
            'algorithm', 'auto', describe('planner when a goal names none')).value
        self.max_speed_mps = self.declare_parameter(
            'max_speed_mps', 0.25, describe('cruise speed of the navigate goals [m/s]')).value
        step = self.declare_parameter(
            'step_duration_s', 0.0,
            describe('planned time per grid step [s]; 0 = cell / max_speed_mps * 1.25')).value
        timing = self.declare_parameter(
            'follow_plan_timing', True,
            describe('send planned arrival times as earliest arrivals')).value
        arrive = self.declare_parameter(
            'arrive_radius_m', 0.12, describe('a cell is reached within this distance [m]')).value
        self.timeout_s = self.declare_parameter(
            'unresponsive_timeout_s', 1.2,
            describe('no pose (or navigate feedback during a goal) for longer: unresponsive [s]')).value
        rejoin = self.declare_parameter(
            'rejoin_wait_s', 3.0,
            describe('how long a mission waits for an unresponsive robot once the rest is done [s]')
        ).value
        answer = self.declare_parameter(
            'answer_timeout_s', ExecutionParams.answer_timeout_s,
            describe('a navigate goal not answered (accepted or rejected) for longer is sent again '
                     '[s]')).value
        factor = self.declare_parameter(
            'mission_time_factor', ExecutionParams.mission_time_factor,
            describe('a fleet goal fails past this times its planned duration plus '
                     'mission_time_margin_s')).value
        margin = self.declare_parameter(
            'mission_time_margin_s', ExecutionParams.mission_time_margin_s,
            describe('added to a fleet goal\'s time limit [s]')).value
        rate = self.declare_parameter('tick_rate_hz', 10.0,
                                      describe('supervision and dispatch rate [Hz]')).value
        self.discovery_wait_s = self.declare_parameter(
            'discovery_wait_s', 20.0,
            describe('a goal naming a robot not yet seen since start waits this long for it [s]')
        ).value
        require_parameters({'step_duration_s': step, 'arrive_radius_m': arrive,
                            'unresponsive_timeout_s': self.timeout_s, 'rejoin_wait_s': rejoin,
                            'tick_rate_hz': rate, 'discovery_wait_s': self.discovery_wait_s,
                            'answer_timeout_s': answer, 'mission_time_factor': factor,
                            'mission_time_margin_s': margin},
                           PARAMETER_RANGES)
        if self.default_algorithm not in [a.value for a in Algorithm]:
            raise ValueError(f'algorithm: unknown {self.default_algorithm!r}; known: '
                             f'{", ".join(a.value for a in Algorithm)}')
        if not (0 < self.max_speed_mps <= DEFAULT_ROBOT.max_linear_speed_m_s):
            raise ValueError(f'max_speed_mps: must be in (0, {DEFAULT_ROBOT.max_linear_speed_m_s:.3f}] '
                             f'm/s, got {self.max_speed_mps}')
        self.grid = layout.grid
        self.fits = self.grid.inflated(self.footprint_m)
        load_compiled()           # the compiled core now, not in the first goal's planning time
        if step <= 0:
            step = self.grid.cell_size_m / self.max_speed_mps * 1.25
        self.exec_params = ExecutionParams(step_duration_s=step, follow_plan_timing=timing,
                                           arrive_radius_m=arrive, rejoin_wait_s=rejoin,
                                           answer_timeout_s=answer, mission_time_factor=factor,
                                           mission_time_margin_s=margin)
        self.robots: dict[str, _Robot] = {}
        self.latched_in: dict[str, str] = {}     # latched member -> its pair's agent name
        self._couplings: Couplings | None = None
        self.execution: FleetExecution | None = None   # ONE plan for every running goal
        self.missions: dict[str, _Mission] = {}          # goal id -> its FleetMove
        for name in names:
            self._add_agent(AgentSpec.robot(name, pose_topic, self.footprint_m))
        self.modes = ModeBoard(names)
        self.zones: dict = {}      # (robot_a, robot_b, mode): cells of a dock or undock under way
        self._started = time.monotonic()
        self._unseen = set(names)       # robots whose pose and navigate server were never seen
        self._seen_waiters: list = []   # (names, deadline, future) of goals accepted meanwhile
        self._server_seen_at: dict[str, float] = {}   # when each unseen robot's server appeared
        for name in names:                  # not heard yet: unresponsive until its first pose
            self.modes.set_responsive(name, NEVER_HEARD)
        self._modes_published = -1
        self.modes_pub = qos.publisher(self, RobotModes, MODES_TOPIC, 'robot_modes')
        self._publish_modes()
        self.create_service(ClaimRobots, CLAIM_SERVICE, self._on_claim)
        qos.subscription(self, Couplings, '/fleet/couplings', 'couplings', 'fleet', self._on_couplings)
        self.map_pub = qos.publisher(self, OccupancyGrid, '/map', 'map')
        self.marker_pub = qos.publisher(self, MarkerArray, '/fleet/markers', 'markers')
        self.reject_pub = qos.publisher(self, GoalRejection, '/fleet/move/rejections',
                                        'fleet_rejections')
        self._last_tick = time.monotonic()
        self._grace_until = 0.0
        self.server = ActionServer(self, FleetMove, '/fleet/move', execute_callback=self._execute,
                                   goal_callback=self._on_goal,
                                   handle_accepted_callback=lambda gh: gh.execute(),
                                   cancel_callback=lambda _gh: CancelResponse.ACCEPT, **ACTION_QOS)
        self._publish_map()
        self.create_timer(1.0 / rate, self._tick)
        self.diagnostics = Diagnostics(self, self._statuses)
        self.get_logger().info(
            f'fleet of {len(names)} robot(s) on {self.grid.name} ({self.grid.width} x '
            f'{self.grid.height} cells of {self.grid.cell_size_m} m), poses from {pose_topic}/fleet, '
            f'{step:.2f} s per plan step')

    # ----- agents --------------------------------------------------------------------------------
    def _add_agent(self, spec: AgentSpec, body: CoupledBody | None = None) -> _Robot:
        robot = _Robot(spec, ActionClient(self, NavigateWaypoints, spec.action_name, **ACTION_QOS),
                       Liveness(timeout_s=self.timeout_s), body=body)
        robot.path_pub = qos.publisher(self, Path, f'/{spec.name}/plan', 'plan')
        # Every robot's pose (the 10 Hz fleet copy of its odometry or fused pose,
        # omnifleet_ros.pose_stream), the newest taken when read (each tick: its arrival time is the
        # liveness time), decoded when used.
        robot.inbox = PoseInbox(on_message=robot.liveness.on_pose)
        key = qos.fleet_key(qos.pose_key(spec.pose_topic))
        robot.subscription = robot.inbox.follow(qos.polled_subscription(
            self, Odometry, fleet_topic(spec.pose_topic), key, 'fleet'))
        self.robots[spec.name] = robot
        return robot

    def _on_couplings(self, msg: Couplings) -> None:
        """Latched pairs become agents (their members are not, meanwhile); released ones go. The
        running plan forgets the agents that change hands (FleetExecution.retire): the members
        at the latch, a released pair once its goal is done."""
        self._couplings = msg
        current = {c.name: c for c in msg.pairs}
        running = self._running()
        for name in [n for n, r in self.robots.items() if r.spec.members and n not in current]:
            if running is not None and not running.retire(name):
                continue                       # its mission ends first (its server is gone)
            robot = self.robots.pop(name)
            robot.client.destroy()
            robot.subscription.destroy()
            self.destroy_publisher(robot.path_pub)
            self.get_logger().info(f'{name}: released; {", ".join(robot.spec.members)} are single '
                                   f'agents again')
        for name, c in current.items():
            if name in self.robots:
                continue
            body = CoupledBody.from_relative(Pose2D(c.b_in_a_x_m, c.b_in_a_y_m, c.b_in_a_theta_rad),
                                             DEFAULT_ROBOT)
            spec = AgentSpec(name, f'/{name}/navigate_waypoints', f'/{name}/odom',
                             float(c.footprint_radius_m or body.footprint_radius_m),
                             (c.robot_a, c.robot_b))
            pair = self._add_agent(spec, body)
            if c.robot_a in self.robots and c.robot_b in self.robots:
                pair.members = (self.robots[c.robot_a], self.robots[c.robot_b])
            if running is not None:
                for member in (c.robot_a, c.robot_b):
                    if not running.retire(member):
                        self.get_logger().warning(f'{name}: {member} latched while the plan has it '
                                                  f'moving; it stays in the plan')
            self.get_logger().info(f'{name}: {c.robot_a} and {c.robot_b} latched; planned as one '
                                   f'agent until they undock')
        self.latched_in = {m: n for n, r in self.robots.items() for m in r.spec.members}
        for c in msg.pairs:      # members this node has not seen dock (it restarted): coupled
            members = [c.robot_a, c.robot_b]
            if all(self.modes.get(m) is not None and not self.modes[m].owner for m in members):
                self.modes.adopt(members, DOCKER, Mode.COUPLED,
                                 partner={c.robot_a: c.robot_b, c.robot_b: c.robot_a}, pair=c.name)
        self._publish_modes()

    # ----- robot modes ---------------------------------------------------------------------------
    def _publish_modes(self) -> None:
        if self.modes.version != self._modes_published:
            self._modes_published = self.modes.version
            self.modes_pub.publish(modes_msg(self.modes, self.get_clock().now().to_msg()))

    def _on_claim(self, request, response):
        """/fleet/claim: another commander (the dock coordinator) claims, changes or releases."""
        robots = list(request.robots)
        partners = list(request.partners)
        try:
            if not request.commander or request.commander == FLEET:
                raise ModeError(f'commander: {request.commander!r} cannot claim through '
                                f'{CLAIM_SERVICE}')
            if request.mode == Mode.IDLE.value:
                self.modes.release(robots, request.commander, request.goal_id)
            else:
                if partners and len(partners) != len(robots):
                    raise ModeError(f'partners: {len(partners)} for {len(robots)} robot(s); one '
                                    f'per robot or none')
                mode = Mode(request.mode) if request.mode in [m.value for m in Mode] else None
                if mode is None:
                    raise ModeError(f'mode: unknown {request.mode!r}; known: '
                                    f'{", ".join(m.value for m in Mode)}')
                refusal, zone = self._zone_refusal(robots, mode)
                if refusal:
                    raise ModeError(refusal)
                self.modes.claim(robots, request.commander, mode, request.goal_id,
                                 partner=dict(zip(robots, partners)), pair=request.pair)
                if zone:       # kept out of every plan, the running one's re-plans too, until it ends
                    self.zones[(robots[0], robots[1], mode)] = zone
                    if self._running() is not None:
                        self._running().static_blocked.update(zone)
            response.accepted, response.reason = True, ''
            self.get_logger().info(f'{request.commander}: {", ".join(robots)} '
                                   f'{request.mode}' + (f' ({request.pair})' if request.pair else ''))
        except ModeError as exc:
            response.accepted, response.reason = False, str(exc)
            self.get_logger().warning(f'{request.commander}: claim of {", ".join(robots)} as '
                                      f'{request.mode} refused: {exc}')
        self._publish_modes()
        return response

    def _footprint(self, robot: _Robot, goal_theta: float | None = None) -> frozenset:
        """Cell offsets a pair covers (at its heading now and, if given, at its goal's)."""
        headings = [robot.pose.theta if robot.pose is not None else 0.0]
        if goal_theta is not None:
            headings.append(goal_theta)
        return pair_cells([robot.body.offset_a, robot.body.offset_b], DEFAULT_ROBOT.footprint_radius_m,
                          headings, self.grid.cell_size_m)

    def _cells_of(self, robot: _Robot) -> list:
        """The cells an agent stands in (a pair: every cell it covers)."""
        if robot.pose is None:
            return []
        try:
            cell = self.grid.world_to_cell(robot.pose.x, robot.pose.y)
        except ValueError:
            return []
        if robot.body is None:      # off its cell's centre, it overlaps a neighbour too
            return body_cells(self.grid, robot.pose.x, robot.pose.y, robot.spec.footprint_radius_m)
        return [c for c in covered(cell, self._footprint(robot)) if self.grid.in_bounds(c)]

    def _dock_zones(self) -> list:
        """The cells of the docks and undocks under way (kept out of every plan)."""
        out = []
        for (a, b, mode), cells in list(self.zones.items()):
            if all(self.modes.get(n) is not None and self.modes[n].mode is mode for n in (a, b)):
                out += cells
            else:
                del self.zones[(a, b, mode)]
        return out

    def _zone_refusal(self, robots: list[str], mode: Mode) -> tuple[str | None, list]:
        """(why a dock or undock of robots[1] to or from robots[0] cannot start now, or None; the
        cells it sweeps). It cannot while another robot stands in those cells or a fleet path still
        crosses them."""
        if mode not in (Mode.DOCKING, Mode.UNDOCKING) or len(robots) != 2:
            return None, []
        a, b = (self.robots.get(n) for n in robots)
        if a is None or b is None or a.pose is None or b.pose is None:
            return (f'robots: no pose of {robots[0] if a is None or a.pose is None else robots[1]} '
                    f'yet'), []
        pa, pb = self._member_poses(a, b)
        zone = dock_zone(self.grid, (pa.x, pa.y), (pb.x, pb.y),
                         b.spec.footprint_radius_m, undock=mode is Mode.UNDOCKING)
        if not zone:
            return (f'robots: {robots[0]} at ({pa.x:.2f}, {pa.y:.2f}) m and {robots[1]} at '
                    f'({pb.x:.2f}, {pb.y:.2f}) m are not both on the map'), []
        own = set(robots) | {n for n, r in self.robots.items() if set(r.spec.members) & set(robots)}
        bodies = {n: self._cells_of(r) for n, r in self.robots.items()
                  if n not in self.latched_in and r.pose is not None}
        running = self._running()
        if running is not None:
            for i, agent in enumerate(running.agents):
                if not running.agents[i].settled:
                    bodies[agent.name] = bodies.get(agent.name, []) + running.cells_ahead(i)
        what = 'docking to' if mode is Mode.DOCKING else 'undocking from'
        hit = intruders(zone, bodies, exclude=own)
        reasons = [f'{n} is in the way of {robots[1]} {what} {robots[0]} (it stands in or is planned '
                   f'through {cells})' for n, cells in sorted(hit.items())]
        walls = [c for c in swept_cells(self.grid, (pa.x, pa.y), (pb.x, pb.y),
                                        b.spec.footprint_radius_m) if self.grid.blocked[c[1], c[0]]]
        if walls:
            reasons.append(f'the way of {robots[1]} {what} {robots[0]} crosses obstacle cell(s) '
                           f'{walls} of the map; bring {robots[1]} beside {robots[0]} first')
        return ('; '.join(reasons) or None), ([] if reasons else zone)

    def _member_poses(self, a: _Robot, b: _Robot) -> tuple[Pose2D, Pose2D]:
        """Where robot_a and robot_b stand: while they are latched, where their pair's own pose puts
        them (the pair's odometry, from all six wheels, is what it drove by; each member's own wheel
        odometry drifts while the two push each other: 12 cm across one 9 m carry of a 20-robot
        shift, which made an undock's way cross a rack that it did not cross on ground truth, and
        the pair stayed docked for good); else their own poses."""
        pair = self.robots.get(self.latched_in.get(a.spec.name, ''))
        if pair is not None and pair.body is not None and pair.inbox is not None \
                and pair.inbox.pose is not None and b.spec.name in pair.spec.members:
            member_a, member_b = pair.body.member_poses(pair.inbox.pose)
            return (member_a, member_b) if pair.spec.members[0] == a.spec.name else (member_b, member_a)
        return a.pose, b.pose

    # ----- inputs --------------------------------------------------------------------------------
    def _pair_heartbeats(self) -> None:
        """Until a new pair's own pose stream arrives (DDS discovers it a moment after the latch),
        its members' pose streams stand for it."""
        for r in self.robots.values():
            if r.members and r.inbox.count == 0:
                last = min(m.inbox.received_s for m in r.members)
                if last > r.liveness.last_pose_s:
                    r.liveness.on_pose(last)

    @staticmethod
    def _verdict(robot: _Robot, now: float) -> str:
        """The robot's liveness verdict now ('' = responsive); the server visibility of an
        unresponsive one whose pose is fresh again (it may recover) is looked at now, not taken from
        an earlier look. Not while its pose is missing: each look asks the DDS graph (py-spy, 100
        robots of which many had missed a pose: 58 % of this node's samples in server_is_ready)."""
        live = robot.liveness
        if not live.responsive and now - live.last_pose_s <= live.timeout_s:
            live.server_ready = robot.client.server_is_ready()
        return live.check(now)

    def _unresponsive(self) -> dict[str, str]:
        self._pair_heartbeats()
        now = time.monotonic()
        verdicts = {n: self._verdict(r, now) for n, r in self.robots.items()}
        return {n: why for n, why in verdicts.items() if why}

    def _running(self) -> FleetExecution | None:
        ex = self.execution
        return ex if ex is not None and not ex.finished else None

    def _check_request(self, goal, unseen) -> str | None:
        """The checks of a goal that need no pose of the ``unseen`` robots."""
        agents = [n for n in self.robots if n not in self.latched_in]
        unresponsive = {n: why for n, why in self._unresponsive().items() if n not in unseen}
        reason = check_move_request(list(goal.robots), [(w.x, w.y, w.theta) for w in goal.goals],
                                    agents, self.fits, unresponsive=unresponsive)
        return reason or check_move_options(goal.algorithm, goal.planning_time_limit_s,
                                            [a.value for a in Algorithm])

    def _check_goal(self, goal) -> str | None:
        names = list(goal.robots)
        running = self._running()
        goals = [(w.x, w.y, w.theta) for w in goal.goals]
        for i, n in enumerate(names[:len(self.robots) + 1]):
            if n in self.latched_in:
                pair = self.latched_in[n]
                return (f'robots[{i}]: {n} is latched in the pair {pair}: move the pair (robots: '
                        f'[{pair}]) or undock it first')
            refused = self.modes.refuses(n, FLEET) if self.modes.get(n) is not None else None
            if refused:
                return f'robots[{i}]: {refused}'
        occupied = {}
        for n, r in self.robots.items():
            if n not in self.latched_in:
                i = running.index(n) if running is not None else None
                if i is None:
                    for cell in self._cells_of(r):
                        occupied[cell] = n
                elif n not in names:   # a robot of the running plan: where it will stay
                    end = running.paths[i][-1]
                    for cell in (covered(end, self._footprint(r)) if r.body is not None else [end]):
                        occupied[cell] = f'{n} (its fleet goal ends there)'

        agents = [n for n in self.robots if n not in self.latched_in]
        reason = check_move_request(names, goals, agents, self.fits,
                                    unresponsive=self._unresponsive(), occupied=occupied)
        if reason:
            return reason
        for i, n in enumerate(names):
            robot = self.robots[n]
            pose = robot.pose
            try:
                cell = self.grid.world_to_cell(pose.x, pose.y)
            except ValueError:
                return f'robots[{i}]: {n} is at ({pose.x:.2f}, {pose.y:.2f}) m, outside the map'
            if self.fits.blocked[cell[1], cell[0]]:
                return f'robots[{i}]: {n} stands in cell {cell}, which is an obstacle cell of the map'
            if robot.body is not None:
                offsets = self._footprint(robot, goals[i][2])
                fits = pair_fits(self.grid, offsets)
                goal_cell = self.grid.world_to_cell(goals[i][0], goals[i][1])
                for what, c in (('stands in', cell), ('is sent to', goal_cell)):
                    if fits.blocked[c[1], c[0]]:
                        cells = sorted(covered(c, offsets))
                        return (f'robots[{i}]: the pair {n} {what} cell {c}, where it does not fit '
                                f'(it covers {cells} there; a pair travels along aisles of its long '
                                f'axis)')
        return check_move_options(goal.algorithm, goal.planning_time_limit_s,
                                  [a.value for a in Algorithm])

    def _on_goal(self, goal) -> GoalResponse:
        waiting = self._unseen.intersection(goal.robots)
        if waiting and time.monotonic() - self._started < self.discovery_wait_s:
            # What needs no robot's pose is checked now (names, sizes, goal cells on the map,
            # options); the rest once the robots are seen.
            reason = guarded(self._check_request, goal, waiting)
            if reason is None:
                self.get_logger().info(f'a fleet goal accepted while {", ".join(sorted(waiting))} '
                                       f'is still being discovered: planned once seen')
                return GoalResponse.ACCEPT
        else:
            reason = guarded(self._check_goal, goal)
        if reason is None:
            return GoalResponse.ACCEPT
        self.get_logger().warning(f'rejected a fleet goal: {reason}')
        self.reject_pub.publish(GoalRejection(goal_sha256=goal_fingerprint(goal),
                                              action_name='/fleet/move', reason=reason))
        return GoalResponse.REJECT

    # ----- the mission ---------------------------------------------------------------------------
    async def _execute(self, goal_handle):
        goal = goal_handle.request
        names = list(goal.robots)
        if self._unseen.intersection(names):      # accepted while discovering: wait, then check
            future = Future()
            self._seen_waiters.append((set(names), self._started + self.discovery_wait_s, future))
            unseen = await future
            reason = (f'{", ".join(unseen)} unresponsive: not seen (pose and navigate server) within '
                      f'{self.discovery_wait_s:g} s of the fleet planner\'s start') if unseen else \
                guarded(self._check_goal, goal)
            if reason:
                self.get_logger().warning(f'fleet goal accepted while discovering, aborted: {reason}')
                goal_handle.abort()
                return Result(error_code=Result.ROBOT_UNRESPONSIVE if unseen else Result.INVALID_GOAL,
                              error_msg=reason)
        goal_id = goal_id_hex(goal_handle)
        claimed = [n for n in names if self.modes.get(n) is not None]
        before = {n: self.modes[n] for n in claimed}
        try:       # a dock may have claimed one since the goal was accepted
            if claimed:
                self.modes.claim(claimed, FLEET, Mode.MOVING, goal_id)
        except ModeError as exc:
            self.get_logger().warning(f'fleet goal refused: {exc}')
            goal_handle.abort()
            return Result(error_code=Result.INVALID_GOAL, error_msg=f'robots: {exc}')
        self._publish_modes()
        now = time.monotonic()
        algorithm = goal.algorithm or self.default_algorithm
        limit = goal.planning_time_limit_s
        goals = [Pose2D(w.x, w.y, w.theta) for w in goal.goals]
        running = self._running()
        static = []
        for n, r in self.robots.items():
            if (n not in names and n not in self.latched_in
                    and (running is None or running.index(n) is None)):
                static += self._cells_of(r)
        static += self._dock_zones()
        t0 = time.perf_counter()
        pairs = [PairFootprint(n, self._footprint(self.robots[n], w.theta))
                 for n, w in zip(names, goal.goals) if self.robots[n].body is not None]
        if running is not None:
            # Merged into the running plan: the moving robots keep their paths; a pair is planned
            # on its footprint around them (and they around it) in space-time.
            execution = running
            for pair in pairs:
                execution.planner.add(pair)
            error = execution.merge(names, goals, [self.robots[n].pose for n in names], now,
                                    goal_id, min(limit, 2.0), static_blocked=static)
            if error:
                for n, mode in before.items():     # give the robots back their earlier modes
                    if mode.owner == FLEET:
                        self.modes.claim([n], FLEET, Mode.MOVING, mode.goal_id)
                    else:
                        self.modes.release([n], FLEET, goal_id)
                self._publish_modes()
                self.get_logger().warning(f'fleet goal not merged: {error}')
                goal_handle.abort()
                return Result(error_code=Result.PLANNING_FAILED,
                              error_msg=f'planning failed: {error}')
        else:
            # A footprint planner even without pairs: a pair's goal may be merged later.
            planner = FootprintPlanner(self.fits, self.grid,
                                       lambda g: grid_planner(g, algorithm, limit), pairs)
            execution = FleetExecution(self.fits, names, goals,
                                       [self.robots[n].pose for n in names], planner,
                                       self.exec_params, static_blocked=static, tag=goal_id)
            self.execution = execution
            error = execution.plan(time.monotonic())
        plan_s = time.perf_counter() - t0
        mission = _Mission(goal_handle, execution, names,
                           index={n: execution.index(n) for n in names},
                           started=now, goal_id=goal_id, claimed=claimed)
        for n in names:
            self.robots[n].arrived_pose = None
        self.missions[goal_id] = mission
        if error:
            self.get_logger().warning(f'planning failed: {error}')
        else:
            for old_id, taken in execution.preempted.items():
                if old_id in self.missions and any(t == goal_id for _n, t in taken):
                    self.get_logger().info(
                        f'fleet goal {old_id[:8]}: {", ".join(n for n, t in taken if t == goal_id)} '
                        f'preempted by fleet goal {goal_id[:8]}')
            self.get_logger().info(
                f'{"merged" if running is not None else "planned"} {len(names)} robot(s) in '
                f'{plan_s * 1000:.0f} ms: makespan {max(len(p) - 1 for p in execution.paths)} '
                f'steps, {execution.graph.edge_count()} dependencies')
            self._publish_plan()
            self._dispatch(time.monotonic())
        if execution.finished:
            self._finish(mission)
        return await mission.future

    def _discover(self, now: float) -> None:
        """Robots seen for the first time (a pose and a visible navigate server); the goals that
        waited for them go on."""
        for name in list(self._unseen):
            robot = self.robots[name]
            if name not in self._server_seen_at and robot.client.server_is_ready():
                self._server_seen_at[name] = now
            if (now - self._server_seen_at.get(name, now) >= SEEN_SETTLE_S
                    and now - robot.liveness.last_pose_s <= self.timeout_s):
                self._unseen.discard(name)
                if not self._unseen:
                    self.get_logger().info(f'every robot seen (its pose and navigate server) '
                                           f'{now - self._started:.1f} s after start')
        for entry in list(self._seen_waiters):
            names, deadline, future = entry
            unseen = sorted(self._unseen & names)
            if not unseen or now >= deadline:
                self._seen_waiters.remove(entry)
                future.set_result(unseen)

    def _tick(self) -> None:
        now = time.monotonic()
        if self._unseen or self._seen_waiters:
            self._discover(now)
        if now - self._last_tick > 1.0:
            # This node itself was busy (e.g. planning a large fleet): its queued messages are not
            # yet taken, so silence now says nothing about the robots. Judge again shortly.
            self._grace_until = now + 0.3
        self._last_tick = now
        for robot in self.robots.values():
            robot.inbox.poll()              # the poses arrived since the last tick: liveness
        self._pair_heartbeats()
        execution = self.execution
        changed = False
        verdict_changed = False
        for name, robot in self.robots.items():
            live = robot.liveness
            # In the grace the last verdict stands, but a robot never heard stays unresponsive
            # (its Liveness starts with no verdict: published idle, it drew goals it refused).
            graced = now < self._grace_until and live.ever_responsive
            reason = live.unresponsive_reason if graced else self._verdict(robot, now)
            if bool(reason) != bool(robot.reported):
                verdict_changed = True
                if reason and not math.isinf(live.last_pose_s):
                    self.get_logger().warning(f'{name} unresponsive: {reason}')
                elif not reason and robot.reported != NEVER_HEARD:
                    self.get_logger().info(f'{name} responsive again')
                robot.reported = reason
            if self.modes.get(name) is not None:
                self.modes.set_responsive(name, reason)
            i = execution.index(name) if self._running() is not None else None
            if i is not None:
                if bool(reason) != execution.agents[i].lost:
                    changed = True
                heard = now - live.last_pose_s <= self.timeout_s and live.server_ready
                execution.set_unresponsive(i, reason, now, recovering=heard)
                if (robot.awaiting_since
                        and robot.inbox.received_s > robot.awaiting_since + POSE_RETRY_S):
                    robot.awaiting_since = 0.0
                    execution.on_fresh_pose(i)
                pose = robot.pose
                if pose is not None:
                    execution.on_pose(i, pose)
                    live.on_position(now, pose.x, pose.y, pose.theta)
                if execution.sent_path_done(i):     # no feedback to wait for: it is done
                    live.on_goal_ended()
        self._publish_modes()
        if verdict_changed:
            self.diagnostics.publish()
        if execution is None:
            return
        if execution.finished:                           # every robot of the plan is done
            for mission in list(self.missions.values()):
                self._finish(mission)
            self.execution = None
            if self._couplings is not None:  # a pair released during the plan goes now
                self._on_couplings(self._couplings)
            return
        for mission in list(self.missions.values()):   # goals whose robots are all done
            if execution.tag_done(mission.goal_id, now):
                self._finish(mission)
        for mission in list(self.missions.values()):
            if mission.goal_handle.is_cancel_requested and not mission.cancel_sent:
                mission.cancel_sent = True             # its robots park out of the others' way
                self._send(execution.cancel_tag(mission.goal_id, now), now)
                if execution.finished:
                    self._finish(mission)
        if execution.finished:
            return
        replans = execution.replans
        self._dispatch(now)
        if execution.replans != replans:
            self.get_logger().info(f're-planned (#{execution.replans}) around '
                                   f'{self._lost_names(execution) or "nobody"}')
            self._publish_plan()
        for mission in list(self.missions.values()):
            mission.ticks += 1
            if changed or mission.ticks % 2 == 0:      # a robot lost or back: say so at once
                self._publish_feedback(mission)
            if execution.finished or execution.tag_done(mission.goal_id, now):
                self._finish(mission)

    def _statuses(self):
        now = time.monotonic()
        out = []
        for name, robot in self.robots.items():
            age = now - robot.liveness.last_pose_s
            values = {'pose_age_s': f'{age:.2f}' if math.isfinite(age) else 'never',
                      'unresponsive_timeout_s': self.timeout_s,
                      'navigate_goals_sent': robot.sent}
            if robot.reported:
                out.append(status(self, 'fleet_planner', 'liveness', ERROR,
                                  f'unresponsive: {robot.reported}', name, values))
            else:
                out.append(status(self, 'fleet_planner', 'liveness', OK, 'responsive', name, values))
        execution = self._running()
        lost = [n for n, r in self.robots.items() if r.reported]
        values = {'unresponsive': ', '.join(lost) or 'none', 'robots': len(self.robots)}
        if execution is not None and self.missions:
            moving = [a.name for a in execution.agents if not a.settled]
            first = min(m.started for m in self.missions.values())
            values.update(mission_robots=', '.join(moving), replans=execution.replans,
                          mission_s=f'{now - first:.1f}', goals=len(self.missions))
            level = WARN if any(execution.index(n) is not None for n in lost) else OK
            text = f'mission of {len(moving)} robot(s) active' + (
                f'; unresponsive: {", ".join(lost)}' if level == WARN else '')
        elif self._unseen:
            values['discovering'] = ', '.join(sorted(self._unseen))
            level, text = WARN, f'discovering: {", ".join(sorted(self._unseen))} not seen yet'
        else:
            level, text = (WARN, f'idle; unresponsive: {", ".join(lost)}') if lost else (OK, 'idle')
        out.append(status(self, 'fleet_planner', 'mission', level, text, '', values))
        return out

    @staticmethod
    def _lost_names(execution: FleetExecution) -> str:
        return ', '.join(a.name for a in execution.agents if a.lost)

    def _dispatch(self, now: float) -> None:
        if self.execution is not None:
            self._send(self.execution.step(now), now)

    def _send(self, commands, now: float) -> None:
        execution = self.execution
        for cmd in commands:
            name = execution.agents[cmd.agent].name
            robot = self.robots[name]
            if cmd.resent_after_s:
                self.get_logger().info(f'{name}: navigate goal not answered in '
                                       f'{cmd.resent_after_s:.1f} s: sent again')
            goal = NavigateWaypoints.Goal()
            goal.waypoints = [Waypoint(x=float(x), y=float(y), theta=float(t))
                              for x, y, t in cmd.waypoints]
            goal.earliest_arrival_s = [float(t) for t in cmd.earliest_arrival_s]
            goal.max_speed_mps = float(self.max_speed_mps)
            goal.commander = FLEET
            robot.sent += 1
            token = robot.sent
            future = robot.client.send_goal_async(
                goal, feedback_callback=lambda _fb, r=robot: r.liveness.on_feedback(time.monotonic()))
            future.add_done_callback(lambda f, e=execution, i=cmd.agent, s=cmd.seq, k=token, t=now:
                                     self._on_answer(e, i, s, k, t, f))

    def _on_answer(self, execution: FleetExecution, i: int, seq: int, token: int, sent: float,
                   future) -> None:
        robot = self.robots.get(execution.agents[i].name)
        if robot is None:                   # a pair released since (FleetExecution.retire)
            return
        try:
            handle = future.result()
        except Exception as exc:  # the transport failed: treat as a rejection
            if not execution.finished:
                execution.on_goal_answer(i, seq, False, f'send failed: {exc}')
            return
        now = time.monotonic()
        if now - sent > SLOW_ANSWER_S:        # a lossy link: its repairs wait for DDS heartbeats
            self.get_logger().info(f'{robot.spec.name}: navigate goal answered {now - sent:.1f} s '
                                   f'after it was sent')
        if token != robot.sent:
            # A goal sent again (unanswered for answer_timeout_s) or superseded: its late
            # acceptance is cancelled, so that only the newest goal can drive the robot.
            if handle.accepted:
                handle.cancel_goal_async()
            return
        robot.liveness.on_goal_answered(handle.accepted, now)
        if not execution.finished:
            unheard = now - robot.inbox.received_s > POSE_STALE_S
            if not handle.accepted and unheard:
                robot.awaiting_since = now
            execution.on_goal_answer(
                i, seq, handle.accepted,
                f'rejected by the navigate server (no pose of {robot.spec.name} heard for '
                f'{now - robot.inbox.received_s:.2f} s)' if unheard
                else 'rejected by the navigate server', transient=unheard)
        if handle.accepted:
            robot.handle = handle
            handle.get_result_async().add_done_callback(
                lambda f, e=execution: self._on_result(e, i, seq, token, f))

    def _on_result(self, execution: FleetExecution, i: int, seq: int, token: int, future) -> None:
        robot = self.robots.get(execution.agents[i].name)
        if robot is None:                   # a pair released since (FleetExecution.retire)
            return
        if token == robot.sent:
            robot.liveness.on_goal_ended()
        if execution.finished:
            return
        response = future.result()
        result = response.result
        succeeded = result.error_code == NavResult.NONE and response.status == GoalStatus.STATUS_SUCCEEDED
        if succeeded:
            p = result.final_pose
            robot.arrived_pose = Pose2D(p.x, p.y, p.theta)
        if result.error_code == NavResult.POSE_STALE and seq == execution.agents[i].seq:
            robot.awaiting_since = time.monotonic()
        elif (result.error_code == NavResult.PREEMPTED and seq == execution.agents[i].seq
                and token == robot.sent):
            self.get_logger().warning(f'{robot.spec.name}: its navigate goal was preempted by '
                                      f'another client: {result.error_msg}')
        execution.on_goal_result(i, seq, result.error_code == NavResult.NONE and
                                         response.status == GoalStatus.STATUS_SUCCEEDED,
                                         result.error_msg,
                                         preempted=result.error_code == NavResult.PREEMPTED,
                                         transient=result.error_code == NavResult.POSE_STALE)

    def _progress_msgs(self, mission: _Mission) -> list[RobotProgress]:
        out = []
        for name in mission.current():
            i = mission.index[name]
            done, total = mission.execution.progress(i)
            msg = RobotProgress(name=name, state=mission.execution.agent_state(i).value,
                                step=done, steps=total)
            msg.progress = 1.0 if mission.execution.agents[i].arrived else (
                done / total if total else 0.0)
            pose = self.robots[name].pose if name in self.robots else None
            if pose is not None:
                msg.pose = pose_to_waypoint(pose)
            out.append(msg)
        return out

    def _publish_feedback(self, mission: _Mission) -> None:
        if mission.goal_handle.is_active:
            mission.goal_handle.publish_feedback(FleetMove.Feedback(robots=self._progress_msgs(mission)))

    def _finish(self, mission: _Mission) -> None:
        if mission.future.done():
            return
        execution = mission.execution
        code, message = execution.error(mission.goal_id)
        result = Result(error_code=int(code), error_msg=message)
        for o in execution.outcomes(mission.goal_id):
            robot = self.robots.get(o.name)      # (a pair released since has gone)
            # An arrived robot's final pose is the one its navigate server judged the arrival on
            # (this node's latest odometry may be a few messages behind).
            pose = None if robot is None else robot.arrived_pose if (
                o.error_code == MissionError.NONE and robot.arrived_pose is not None) else robot.pose
            result.outcomes.append(RobotOutcome(
                name=o.name, error_code=int(o.error_code), error_msg=o.error_msg,
                final_pose=pose_to_waypoint(pose) if pose is not None else Waypoint()))
        self._publish_feedback(mission)
        gh = mission.goal_handle
        if gh.is_active:
            if code == MissionError.NONE:
                gh.succeed()
            elif code == MissionError.CANCELED and gh.is_cancel_requested:
                gh.canceled()
            else:
                gh.abort()
        took = time.monotonic() - mission.started
        if code == MissionError.NONE:
            self.get_logger().info(f'fleet goal done in {took:.1f} s: {len(mission.names)} robot(s) '
                                   f'arrived ({execution.replans} re-plans)')
        else:
            self.get_logger().warning(f'fleet goal ended after {took:.1f} s: {message}')
        self.missions.pop(mission.goal_id, None)
        mine = [n for n in mission.claimed if self.modes[n].goal_id == mission.goal_id]
        try:                                   # (a newer goal's robots stay its)
            if mine:
                self.modes.release(mine, FLEET, mission.goal_id)
        except ModeError as exc:
            self.get_logger().warning(f'releasing {", ".join(mine)}: {exc}')
        self._publish_modes()
        if self._couplings is not None:      # a pair released during the mission goes now
            self._on_couplings(self._couplings)
        mission.future.set_result(result)

    # ----- visualisation -------------------------------------------------------------------------
    def _publish_map(self) -> None:
        msg = OccupancyGrid()
        msg.header.frame_id = 'map'
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.info.resolution = float(self.grid.cell_size_m)
        msg.info.width = self.grid.width
        msg.info.height = self.grid.height
        msg.info.origin.orientation.w = 1.0
        msg.data = self.grid.to_occupancy_data()
        self.map_pub.publish(msg)

    def _publish_plan(self) -> None:
        execution = self.execution
        if execution is None or execution.graph is None:
            return
        now = self.get_clock().now()
        step = self.exec_params.step_duration_s
        ahead = execution.plan_t0_s - time.monotonic()    # the plan's step 0, from now [s]
        markers = MarkerArray()
        markers.markers.append(Marker(action=Marker.DELETEALL))
        for i, name in enumerate(a.name for a in execution.agents):
            if execution.agents[i].retired or name not in self.robots:
                continue                    # out of the plan: its robots have another commander
            path = Path()
            path.header.frame_id = 'map'
            path.header.stamp = now.to_msg()
            goal_theta = execution.agents[i].goal_pose.theta
            cells = execution.paths[i]
            for t, cell in enumerate(cells):
                x, y = self.grid.cell_to_world(cell)
                ps = PoseStamped()
                ps.header.frame_id = 'map'
                ps.header.stamp = (now + Duration(seconds=t * step + ahead)).to_msg()
                ps.pose.position.x, ps.pose.position.y = x, y
                ps.pose.orientation = yaw_to_quaternion(goal_theta if t == len(cells) - 1
                                                        else execution.agents[i].heading_rad)
                path.poses.append(ps)
            self.robots[name].path_pub.publish(path)
            r, g, b = _COLOURS[i % len(_COLOURS)]
            line = Marker(type=Marker.LINE_STRIP, action=Marker.ADD, ns='plan', id=i)
            line.header = path.header
            line.scale.x = 0.04
            line.color.r, line.color.g, line.color.b, line.color.a = r, g, b, 0.9
            line.pose.orientation.w = 1.0
            for ps in path.poses:
                line.points.append(ps.pose.position)
            goal = Marker(type=Marker.CYLINDER, action=Marker.ADD, ns='goal', id=i)
            goal.header = path.header
            goal.pose = path.poses[-1].pose
            goal.scale.x = goal.scale.y = 2 * self.footprint_m
            goal.scale.z = 0.02
            goal.color.r, goal.color.g, goal.color.b, goal.color.a = r, g, b, 0.5
            markers.markers += [line, goal]
        self.marker_pub.publish(markers)

    def shutdown_hook(self) -> None:
        execution = self._running()
        if execution is None:
            return
        execution.cancel()
        for a in execution.agents:           # stop every robot of the plan where it is
            if a.name not in self.robots:
                continue
            handle = self.robots[a.name].handle
            if handle is not None:
                handle.cancel_goal_async()
        for mission in list(self.missions.values()):
            self._finish(mission)


def main(argv=None) -> int:
    return run_node(FleetPlanner, argv, keep_going=True, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
