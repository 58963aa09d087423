"""dock_coordinator: docks two robots (/fleet/dock), is the latched pair's bridge, undocks them.

Actions:
  /fleet/dock    omnifleet_interfaces/action/Dock    robot_b docks to robot_a (MODE_LATERAL: beside it
                                                      on its +y side; MODE_LONGITUDINAL: behind it)
  /fleet/undock  omnifleet_interfaces/action/Undock  release a pair, separate, give both robots back
A latched pair is a robot: this node is its bridge (/<a>_<b>/cmd_vel in, each member's cmd_vel out;
/<a>_<b>/odom out, the pose of its reference point, midway between the centres, robot_a's heading),
and the navigate server that hosts robot_a serves /<a>_<b>/navigate_waypoints for it (from
/fleet/couplings); the dock succeeds once that server is visible.
Topic /fleet/couplings (omnifleet_interfaces/Couplings, transient local): every latched pair, sent
when one latches or is released (localization feeds a latched member the pair's rigid motion; the
fleet planner plans a pair as one agent).
The dock and the undock follow the procedure's state machine (omnifleet_core/docking/procedure.py:
checking, staging, arming, aligning, interlocking, backing_off, latched, undocking, separating); this
node does what each stage asks: the staging move with robot_b's own navigate_waypoints (to 15 cm
before contact, from robot_a's pose on ``pose_topic``), the latch (/<robot_b>/latch, std_srvs/SetBool,
served by its bridge), the fine stage's ticks (robot_b's wheel odometry on ``odom_topic``, its
relative-pose sensor /<robot_b>/dock_sensor, its latch switch /<robot_b>/latch_engaged; the twist on
/<robot_b>/cmd_vel), the release and the separation move. Bumps are seen as robot_b senses them
(docking/bump.py); nothing simulator-only is read, so the same dock runs through mock_bridge and
through the bridge's serial driver and the firmware. A robot_b without dock_sensor or latch_engaged publishers is
refused (INVALID_GOAL, the sensor named) before anything moves.
The pair's bridge (omnifleet_ros/pair_bridge.py, hosted here while latched): each member's cmd_vel
is the pair's twist at its own offset, pre-compensated for the wheels' PWM dead zone (parameter
pwm_dead_zone; default the nominal robot's). Its odom: the six wheels' fit for the translation,
robot_a's z gyro (/<robot_a>/imu, followed from the dock on; parameter pair_gyro) for the rotation,
or with a fused ``pose_topic`` the members' fused poses.

TF: while latched, the pair's frame ``<a>_<b>/base_link`` (its reference point, robot_a's heading)
hangs from ``<robot_a>/base_link`` on /tf, stamped with robot_a's odometry (one TFMessage per control
tick for every pair). /diagnostics (1 Hz): each dock's stage and retries, each pair's member poses,
the last failed dock.

Goals are validated in the goal callback; the reason of a rejection is published on
<action>/rejections (omnifleet_interfaces/GoalRejection). Parameters: see ``__init__``.
The fleet planner (if running) plans a latched pair as one agent (it follows /fleet/couplings).

Undock on odometry poses (``pose_topic`` is ``odom_topic``): once the latch is open, before the
separation move, each member's odometry is re-seeded where the pair's pose puts it
(/<member>/set_odometry, geometry_msgs/PoseWithCovarianceStamped in <member>/odom, served by its
bridge; sent once, then waited for on its odometry, up to RESEED_WAIT_S): while latched its own
wheels slipped against the latch and its odometry drifted with them; the pair's pose (all six wheels
and robot_a's gyro) does not take that slip. With a fused ``pose_topic`` none is sent: the members'
fused poses followed the pair's rigid motion all along (localization_node), and the odometry frame
stays continuous.

One commander per robot (docs/commanders.md): before it moves them, the coordinator claims both robots
from the fleet planner (/fleet/claim, omnifleet_interfaces/ClaimRobots: docking, then coupled; at an
undock, undocking) and gives them back (idle) when the dock fails, is canceled or the undock ends; a
dock for a robot the fleet is moving is rejected with the fleet's reason (/fleet/robot_modes). Its
navigate goals (staging, separation) carry ``commander: dock_coordinator``. Without a fleet planner
(parameter require_fleet false and no /fleet/claim server) it docks without claims.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import Dock, NavigateWaypoints, Undock
from omnifleet_interfaces.msg import Coupling, Couplings, GoalRejection, RobotModes
from omnifleet_interfaces.srv import ClaimRobots
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool
from tf2_msgs.msg import TFMessage

from omnifleet_core.docking import (AlignerConfig, CoupledBody, DockError, DockGeometry,
                                    DockingSequence, RelativePoseReading,
                                    SequenceConfig, dock_mode)
from omnifleet_core.docking.procedure import FINE, DockProcedure, Stage
from omnifleet_core.fleet.modes import DOCKER, Mode
from omnifleet_core.geometry import Pose2D
from omnifleet_core.fleet.requests import check_dock_request, check_undock_request
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.description import planar_transform
from omnifleet_core.validation import guarded, require_parameters
from omnifleet_ros.conversions import odometry_seed, pose_to_waypoint, quaternion_to_yaw
from omnifleet_ros.diagnostics import ERROR, OK, WARN, Diagnostics, status
from omnifleet_ros.pair_bridge import GyroFeed, PairBridge
from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.pose_inbox import MessageInbox, OdometryHistory, PoseInbox
from omnifleet_ros.robot_modes import (CLAIM_SERVICE, MODES_TOPIC, goal_id_hex,
                                       modes_from_msg)
from omnifleet_ros.tf_publishing import TF_TOPIC, seconds_to_stamp, transform_stamped
from omnifleet_ros import qos
from omnifleet_ros.qos import ACTION_QOS

NavResult = NavigateWaypoints.Result
STALE_WAIT_S = 10.0   # a staging move stopped on a stale pose: re-sent once the pose is fresh, within [s]
CAUGHT_UP_S = 0.3     # a fused pose this close behind the odometry is caught up [s]
RESEED_WAIT_S = 2.0   # an undock waits this long for the members' re-seeded odometry [s]
# A member's odometry this close to its re-seed has taken it (the members stand: the pair stopped).
RESEED_TOLERANCE_M = 0.005
RESEED_TOLERANCE_RAD = 0.01
# Where the coordinator's numeric parameters are correct: (low, high, unit[, low excluded]).
PARAMETER_RANGES = {'control_rate_hz': (1.0, 200.0, 'Hz'), 'pose_timeout_s': (0.0, 60.0, 's', True),
                    'pwm_dead_zone': (0.0, 0.5, ''),
                    'max_retries': (0, 100, ''),
                    'staging_speed_mps': (0.0, DEFAULT_ROBOT.max_linear_speed_m_s, 'm/s', True),
                    'sensor_timeout_s': (0.0, 60.0, 's', True)}


def coupled_name(robot_a: str, robot_b: str) -> str:
    """The pair's namespace: '<robot_a>_<robot_b>'."""
    return f'{robot_a}_{robot_b}'


class _Member:
    """What the coordinator knows of one robot and how it talks to it."""

    def __init__(self, name: str):
        self.name = name
        # High-rate inputs of every robot stay serialized until read (raw subscriptions): the
        # coordinator follows the whole fleet but uses a robot's streams only while it docks.
        self.pose_inbox = PoseInbox()
        self.odom_inbox = self.pose_inbox      # a separate one when odom is not the pose topic
        self.wheel_inbox = MessageInbox(JointState)
        self.engaged = False                     # the latch sensor
        self.engaged_time = -math.inf
        self.odom_history = OdometryHistory(100)   # (header stamp [s], odom pose): 2 s at 50 Hz
        self.readings: list[tuple[float, float, str, Pose2D]] = []  # (arrival, stamp, frame, pose)
        self.busy = ''                                       # '', 'docking', or the pair's name
        self.gyro: GyroFeed | None = None    # its z gyro, robot_a of a dock's, from its dock on
        self.cmd_pub = None
        self.nav = None
        self.latch_client = None
        self.seed_pub = None                 # its set_odometry, from its first latch on

    @property
    def pose(self) -> Pose2D | None:
        return self.pose_inbox.pose

    @property
    def pose_time(self) -> float:
        """When the newest pose arrived [s, monotonic]."""
        return self.pose_inbox.received_s

    @property
    def odom(self) -> Pose2D | None:
        """Wheel odometry, for the fine stage's increments."""
        return self.odom_inbox.pose

    @property
    def wheel_angles(self) -> list[float] | None:
        msg = self.wheel_inbox.message
        return list(msg.position) if msg is not None else None


@dataclass
class _Docking:
    goal_handle: object
    a: _Member
    b: _Member
    geometry: DockGeometry
    procedure: DockProcedure
    nav_handle: object = None
    future: Future = field(default_factory=Future)    # set when the fine stage ends
    t0: float = 0.0
    last_odom: Pose2D | None = None


@dataclass
class _Pair:
    name: str
    a: _Member
    b: _Member
    geometry: DockGeometry
    body: CoupledBody
    procedure: DockProcedure
    bridge: PairBridge


class DockCoordinator(Node):
    def __init__(self):
        super().__init__('dock_coordinator')
        self.group = ReentrantCallbackGroup()

        def param(name, default, text):
            return self.declare_parameter(name, default, ParameterDescriptor(description=text)).value

        robots = self.declare_parameter(
            'robots', Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description='robots to watch from the start (others on first use)')
        ).value or []
        self.pose_topic = param('pose_topic', 'odom', 'nav_msgs/Odometry topic of each robot\'s pose '
                                '(staging, pair start; the frame of the navigate servers\' goals)')
        self.odom_topic = param('odom_topic', 'odom', 'wheel odometry topic (fine-stage increments)')
        rate = param('control_rate_hz', 20.0, 'fine alignment and coupled control rate [Hz]')
        self.pose_timeout_s = param('pose_timeout_s', 0.5, 'a pose older than this is stale [s]')
        # Default: the robot's closed loop through its firmware's PID (RobotParams.drive_dead_zone),
        # which a real robot has; the launcher gives the mock bridge's open-loop plant its noise
        # profile's figure.
        self.pwm_dead_zone = param('pwm_dead_zone', float(DEFAULT_ROBOT.drive_dead_zone),
                                   'the drive\'s PWM dead zone, pre-compensated (0 for ideal drives)')
        self.max_retries = param('max_retries', 3, 'latch attempts after the first before failing')
        self.staging_speed_mps = param('staging_speed_mps', 0.15, 'speed of the staging move [m/s]')
        self.sensor_timeout_s = param('sensor_timeout_s', 2.0,
                                      'fail the dock when the relative-pose sensor is silent this long [s]')
        self.inject_miss_robots = list(self.declare_parameter(
            'inject_miss_robots', Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description='fault injection (tests): when robot_b is one of these, '
                                            'its first attempt aims 10 mm off the docked pose')
        ).value or [])
        require_parameters({'control_rate_hz': rate, 'pose_timeout_s': self.pose_timeout_s,
                            'pwm_dead_zone': self.pwm_dead_zone,
                            'max_retries': self.max_retries, 'staging_speed_mps': self.staging_speed_mps,
                            'sensor_timeout_s': self.sensor_timeout_s}, PARAMETER_RANGES)
        self.pair_gyro = param('pair_gyro', True, 'a latched pair\'s rotation from robot_a\'s z gyro '
                               '(false: from its six wheels, for a robot without one)')
        self.require_fleet = param('require_fleet', False,
                                   'a fleet planner is configured: dock only with its /fleet/claim')
        self.members: dict[str, _Member] = {}
        self.dockings: dict[str, _Docking] = {}          # by robot_b's name
        self.pairs: dict[str, _Pair] = {}
        for name in robots:
            self._member(name)
        self.dock_reject = qos.publisher(self, GoalRejection, '/fleet/dock/rejections',
                                         'fleet_rejections')
        self.undock_reject = qos.publisher(self, GoalRejection, '/fleet/undock/rejections',
                                           'fleet_rejections')
        self.couplings_pub = qos.publisher(self, Couplings, '/fleet/couplings', 'couplings')
        self._publish_couplings()
        self.modes = {}                                  # robot -> RobotMode (/fleet/robot_modes)
        qos.subscription(self, RobotModes, MODES_TOPIC, 'robot_modes', 'dock',
                         lambda msg: setattr(self, 'modes', modes_from_msg(msg)),
                         callback_group=self.group)
        self.claim_client = self.create_client(ClaimRobots, CLAIM_SERVICE, callback_group=self.group)
        self.dock_server = ActionServer(
            self, Dock, '/fleet/dock', execute_callback=self._execute_dock,
            goal_callback=self._on_dock_goal, cancel_callback=lambda _gh: CancelResponse.ACCEPT,
            callback_group=self.group, **ACTION_QOS)
        self.undock_server = ActionServer(
            self, Undock, '/fleet/undock', execute_callback=self._execute_undock,
            goal_callback=self._on_undock_goal, cancel_callback=lambda _gh: CancelResponse.REJECT,
            callback_group=self.group, **ACTION_QOS)
        self.create_timer(1.0 / rate, self._tick, callback_group=self.group)
        self.tf_pub = qos.publisher(self, TFMessage, TF_TOPIC, 'tf')
        self.last_failure = ''
        self.diagnostics = Diagnostics(self, self._statuses, callback_group=self.group)

    # Robots --------------------------------------------------------------------------------------
    def _member(self, name: str) -> _Member:
        if name in self.members:
            return self.members[name]
        m = _Member(name)
        g = self.group
        # Depth 1 where only the latest value matters: a busy process then works on fresh data
        # instead of a backlog (the pair's control would otherwise run on delayed poses).
        if self.odom_topic != self.pose_topic:
            m.odom_inbox = PoseInbox()
            qos.subscription(self, Odometry, f'/{name}/{self.pose_topic}', qos.pose_key(self.pose_topic),
                             'dock', m.pose_inbox.on_raw, callback_group=g, raw=True)

        def on_odom(data: bytes, m=m) -> None:
            m.odom_inbox.on_raw(data)
            m.odom_history.on_raw(data)
        qos.subscription(self, Odometry, f'/{name}/{self.odom_topic}', qos.pose_key(self.odom_topic),
                         'dock', on_odom, callback_group=g, raw=True)
        qos.subscription(self, JointState, f'/{name}/wheel_states', 'wheel_states', 'dock',
                         m.wheel_inbox.on_raw, callback_group=g, raw=True)
        qos.subscription(self, Bool, f'/{name}/latch_engaged', 'latch_engaged', 'dock',
                         lambda msg, m=m: self._on_engaged(m, msg), callback_group=g)
        qos.subscription(self, PoseStamped, f'/{name}/dock_sensor', 'dock_sensor', 'dock',
                         lambda msg, m=m: self._on_reading(m, msg), callback_group=g)
        m.cmd_pub = qos.publisher(self, Twist, f'/{name}/cmd_vel', 'cmd_vel')
        m.nav = ActionClient(self, NavigateWaypoints, f'/{name}/navigate_waypoints', callback_group=g,
                             **ACTION_QOS)
        m.latch_client = self.create_client(SetBool, f'/{name}/latch', callback_group=g)
        self.members[name] = m
        return m

    def _on_engaged(self, m: _Member, msg: Bool) -> None:
        m.engaged = bool(msg.data)
        m.engaged_time = time.monotonic()

    def _on_reading(self, m: _Member, msg: PoseStamped) -> None:
        p = msg.pose
        m.readings.append((time.monotonic(), _stamp_s(msg.header.stamp), msg.header.frame_id,
                           Pose2D(p.position.x, p.position.y, quaternion_to_yaw(p.orientation))))
        del m.readings[:-50]

    def _missing_sensor(self, m: _Member) -> str | None:
        """Why ``m`` cannot dock for want of a docking sensor, or None: the fine stage needs its
        relative-pose sensor (dock_sensor) and its latch sensor (latch_engaged) to be published."""
        for topic, what in (('dock_sensor', 'relative-pose sensor'), ('latch_engaged', 'latch sensor')):
            if self.count_publishers(f'/{m.name}/{topic}') == 0:
                return f'{m.name} has no {what} (nothing publishes /{m.name}/{topic})'
        return None

    def _fresh(self, m: _Member) -> bool:
        return time.monotonic() - m.pose_time <= self.pose_timeout_s

    def _caught_up(self, m: _Member) -> bool:
        """Fresh, and (a fused pose) stamped within CAUGHT_UP_S of the newest odometry."""
        if not self._fresh(m):
            return False
        if m.odom_inbox is m.pose_inbox:
            return True
        lag = m.odom_inbox.stamp_s - m.pose_inbox.stamp_s
        return not lag > CAUGHT_UP_S        # nan (no odometry yet) counts as caught up

    # Dock ----------------------------------------------------------------------------------------
    def _reject(self, pub, action: str, goal, reason: str) -> GoalResponse:
        self.get_logger().warning(f'{action}: rejected a goal: {reason}')
        pub.publish(GoalRejection(goal_sha256=goal_fingerprint(goal), action_name=action, reason=reason))
        return GoalResponse.REJECT

    def _known_robots(self) -> list[str]:
        """The robots a dock may name: those watched from the start and any whose pose is
        published (a robot not watched yet is subscribed to on first use)."""
        known = set(self.members)
        suffix = f'/{self.pose_topic}'
        for topic, _types in self.get_topic_names_and_types():
            name = topic[1:-len(suffix)] if topic.endswith(suffix) else ''
            if name and '/' not in name and self.count_publishers(topic) > 0:
                known.add(name)
        return sorted(known)

    def _check_dock_goal(self, goal) -> str | None:
        reason = check_dock_request(goal.robot_a, goal.robot_b, self._known_robots())
        if reason is None:
            try:
                dock_mode(goal.mode)
            except ValueError as exc:
                reason = str(exc)
        return reason

    def _on_dock_goal(self, goal) -> GoalResponse:
        reason = guarded(self._check_dock_goal, goal)
        if reason is None:
            for field_name in ('robot_a', 'robot_b'):
                name = getattr(goal, field_name)
                m = self.members.get(name)
                if m is not None and m.busy:
                    reason = (f'{field_name}: {name} is busy ({m.busy}); undock it or wait for its '
                              f'dock to end')
                    break
                # What the fleet says (the claim in execute decides; this answers at once).
                if self.modes and self.count_publishers(MODES_TOPIC) > 0:
                    mode = self.modes.get(name)
                    refused = (f'{name} is not a robot of the fleet ({", ".join(self.modes)})'
                               if mode is None else mode.refuses(DOCKER))
                    if refused:
                        reason = f'{field_name}: {refused}'
                        break
        if reason is not None:
            return self._reject(self.dock_reject, '/fleet/dock', goal, reason)
        return GoalResponse.ACCEPT

    async def _execute_dock(self, gh):
        goal = gh.request
        a, b = self._member(goal.robot_a), self._member(goal.robot_b)
        if a.busy or b.busy:
            return self._dock_result(gh, None, DockError.INVALID_GOAL,
                                     f'{a.name if a.busy else b.name} became busy')
        a.busy = b.busy = 'docking'
        self._watch_gyro(a)               # robot_a stands through the dock: its gyro's bias is learned
        geometry = DockGeometry(dock_mode(goal.mode), DEFAULT_ROBOT)
        misses = 1 if b.name in self.inject_miss_robots else 0
        sequence = DockingSequence(
            geometry, SequenceConfig(max_retries=int(self.max_retries), miss_attempts=misses,
                                     sensor_timeout_s=float(self.sensor_timeout_s)),
            AlignerConfig(pwm_dead_zone=float(self.pwm_dead_zone)), DEFAULT_ROBOT)
        d = _Docking(gh, a, b, geometry, DockProcedure(sequence, b.name))
        goal_id = goal_id_hex(gh)
        claimed = False
        try:
            refused = await self._claim([a.name, b.name], Mode.DOCKING, goal_id, [b.name, a.name])
            if refused:
                return self._dock_result(gh, None, DockError.INVALID_GOAL, refused)
            claimed = True
            self.dockings[b.name] = d
            return await self._run_dock(d)
        finally:
            self.dockings.pop(b.name, None)
            if b.busy == 'docking':
                b.busy = ''
            if a.busy == 'docking':
                a.busy = ''
                if claimed:              # not coupled: both robots go back to the fleet
                    await self._claim([a.name, b.name], Mode.IDLE, goal_id)

    async def _claim(self, robots: list[str], mode: Mode, goal_id: str, partners=(),
                     pair: str = '') -> str | None:
        """Claim ``robots`` from the fleet planner into ``mode`` (idle: give them back); the
        fleet's reason when it refuses, else None. Without a fleet planner (require_fleet false and
        no /fleet/claim server): None."""
        if not self.claim_client.service_is_ready():
            if not self.require_fleet:
                return None
            for _ in range(20):           # discovery of a (re)started fleet planner
                await self._wait(0.1)
                if self.claim_client.service_is_ready():
                    break
            else:
                return (f'the fleet planner ({CLAIM_SERVICE}) is not available: the fleet decides '
                        f'who commands {" and ".join(robots)}')
        request = ClaimRobots.Request(commander=DOCKER, robots=list(robots), mode=Mode(mode).value,
                                      goal_id=goal_id, partners=list(partners), pair=pair)
        future = self.claim_client.call_async(request)
        for _ in range(100):
            if future.done():
                break
            await self._wait(0.05)
        if not future.done():
            return f'the fleet planner did not answer the {Mode(mode).value} claim within 5 s'
        answer = future.result()
        if not answer.accepted:
            self.get_logger().warning(f'claim of {", ".join(robots)} as {Mode(mode).value} '
                                      f'refused: {answer.reason}')
        return None if answer.accepted else answer.reason

    async def _wait(self, seconds: float) -> None:
        """Let the executor run for ``seconds`` (a future completed by a one-shot timer)."""
        future = Future()
        timer = None

        def done():
            timer.cancel()
            if not future.done():
                future.set_result(None)
        timer = self.create_timer(seconds, done, callback_group=self.group)
        await future
        self.destroy_timer(timer)

    async def _run_dock(self, d: _Docking):
        gh, a, b = d.goal_handle, d.a, d.b
        # Up to 5 s for first poses: a robot not watched from the start (parameter robots) is
        # subscribed to on first use, and discovery over DDS takes a moment on a busy machine.
        for _ in range(50):
            if self._unresponsive(a, b) is None and self._missing_sensor(b) is None:
                break
            await self._wait(0.1)
        # Before anything moves: without its relative-pose sensor or its latch switch robot_b could
        # neither align nor know it latched (a latch that "engages" unsensed is a false success).
        proc = d.procedure
        out = proc.checked(self._missing_sensor(b), self._unresponsive(a, b))
        if out is not None:
            return self._dock_result(gh, d, out.code, out.message)
        # 1. Staging: the coarse approach with robot_b's own navigation.
        self._dock_feedback(d)
        while True:
            staging = d.geometry.staging_pose(a.pose)
            nav_goal = NavigateWaypoints.Goal()
            nav_goal.waypoints = [pose_to_waypoint(staging)]
            nav_goal.max_speed_mps = float(self.staging_speed_mps)
            # Coarse: the fine stage servoes to staging on the relative-pose sensor anyway.
            nav_goal.position_tolerance_m = 0.02
            nav_goal.heading_tolerance_rad = 0.05
            nav_goal.commander = DOCKER
            handle = await b.nav.send_goal_async(nav_goal)
            if not handle.accepted:
                out = proc.staging_ended(False, math.inf, False, f'it rejected the staging goal (see '
                                         f'/{b.name}/navigate_waypoints/rejections)')
                return self._dock_result(gh, d, out.code, out.message)
            d.nav_handle = handle
            response = await handle.get_result_async()
            d.nav_handle = None
            if gh.is_cancel_requested:
                out = proc.cancel()
                return self._dock_result(gh, d, out.code, out.message)
            ok = response.status == GoalStatus.STATUS_SUCCEEDED
            distance = b.pose.distance_to(staging) if b.pose is not None else math.inf
            out = proc.staging_ended(ok, distance, response.result.error_code == NavResult.TIMEOUT,
                                     response.result.error_msg or str(response.status),
                                     pose_stale=response.result.error_code == NavResult.POSE_STALE)
            if out is not None:
                return self._dock_result(gh, d, out.code, out.message)
            if not ok:
                self.get_logger().warning(f'{b.name}: {proc.transitions[-1][2]}')
            if proc.stage is not Stage.STAGING:
                break
            # Stopped on a stale or lagging pose: again once robot_b's pose is fresh and caught up
            # with its odometry (waiting up to STALE_WAIT_S; a pose still stale then gets the
            # staging goal refused, which ends the dock with the reason).
            for _ in range(int(STALE_WAIT_S / 0.1)):
                if self._caught_up(b) or gh.is_cancel_requested:
                    break
                await self._wait(0.1)
        # 2. Arm the latch.
        answer = await b.latch_client.call_async(SetBool.Request(data=True))
        out = proc.armed(answer.success, answer.message)
        if out is not None:
            return self._dock_result(gh, d, out.code, out.message)
        # 3. Fine stage, stepped by the control timer until the procedure latches or ends.
        b.readings.clear()
        d.t0 = time.monotonic()
        d.last_odom = b.odom
        out = await d.future
        if proc.stage is Stage.LATCHED:
            name = coupled_name(a.name, b.name)
            refused = await self._claim([a.name, b.name], Mode.COUPLED, goal_id_hex(gh),
                                        [b.name, a.name], name)
            if refused:                   # latched all the same: the couplings tell the fleet
                self.get_logger().warning(f'{name}: the fleet refused the coupled mode: {refused}')
            return await self._couple(d)
        return self._dock_result(gh, d, out.code, out.message, proc.status)

    def _unresponsive(self, a: _Member, b: _Member) -> str | None:
        """Why robot_a or robot_b cannot dock now (no pose, no odometry, no server), or None."""
        for m in (a, b):
            if not self._fresh(m):
                return f'no pose of {m.name} on /{m.name}/{self.pose_topic}'
        if b.odom is None:
            return f'no odometry of {b.name} on /{b.name}/{self.odom_topic}'
        if not b.nav.server_is_ready():
            return f'/{b.name}/navigate_waypoints is not available'
        if not b.latch_client.service_is_ready():
            return f'/{b.name}/latch is not available (no latch on {b.name}?)'
        return None

    def _dock_feedback(self, d: _Docking) -> None:
        status = d.procedure.status
        fb = Dock.Feedback()
        fb.state = int(d.procedure.feedback_state)
        fb.retry = status.retry
        errors = status.errors
        if errors is not None:
            fb.lateral_error_m = float(errors.lateral_m)
            fb.longitudinal_error_m = float(errors.longitudinal_m)
            fb.heading_error_rad = float(errors.heading_rad)
        d.goal_handle.publish_feedback(fb)

    def _dock_result(self, gh, d: _Docking | None, code: int, message: str, status=None,
                     name: str = ''):
        result = Dock.Result()
        result.coupled_name = name
        result.error_code = int(code)
        result.error_msg = message
        if status is not None:
            result.retries = status.retry
            if status.errors is not None:
                result.lateral_error_m = float(status.errors.lateral_m)
                result.longitudinal_error_m = float(status.errors.longitudinal_m)
                result.heading_error_rad = float(status.errors.heading_rad)
        if d is not None and code != DockError.NONE:
            d.b.cmd_pub.publish(Twist())
            if d.procedure.latch_armed and d.b.latch_client.service_is_ready():
                d.b.latch_client.call_async(SetBool.Request(data=False))
        if code not in (DockError.NONE, DockError.CANCELED) and d is not None:
            self.last_failure = f'{d.a.name}_{d.b.name}: {DockError(code).name}: {message}'
        if code == DockError.NONE:
            gh.succeed()
            self.get_logger().info(f'dock {result.coupled_name}: latched')
        elif code == DockError.CANCELED:
            gh.canceled()
        else:
            gh.abort()
            self.get_logger().warning(f'dock failed ({DockError(code).name}): {message}')
        return result

    def _dock_tick(self, d: _Docking, now: float) -> None:
        gh, b, proc = d.goal_handle, d.b, d.procedure
        if gh.is_cancel_requested and proc.stage is Stage.STAGING and d.nav_handle is not None:
            d.nav_handle.cancel_goal_async()
            d.nav_handle = None
            return
        if proc.stage not in FINE or d.future.done():
            return
        if gh.is_cancel_requested:
            out = proc.cancel()
        elif not self._fresh(b):
            out = proc.lost(f'no pose of {b.name} for {now - b.pose_time:.2f} s')
        else:
            increment = b.odom.relative_to(d.last_odom)
            d.last_odom = b.odom
            beacon = f'{d.a.name}/base_link'
            # A reading is robot_b's pose at its stamp: carry it forward by robot_b's odometry since
            # then (the bridge's clock stamps both), so that late readings do not pull the estimate
            # back.
            readings = [RelativePoseReading(t - d.t0, p.compose(self._moved_since(b, stamp)))
                        for t, stamp, frame, p in b.readings if frame == beacon]
            b.readings.clear()
            # Only a sensor state received after arming counts (an old one may predate a release).
            engaged = b.engaged and b.engaged_time > d.t0
            seen = len(proc.transitions)
            cmd = proc.tick(now - d.t0, increment, readings, engaged)
            for _frm, to, why in proc.transitions[seen:]:
                if to is Stage.BACKING_OFF:
                    self.get_logger().warning(
                        f'dock {d.a.name}_{b.name}: {why}; backing off to staging (retry '
                        f'{proc.status.retry} of {self.max_retries})')
                else:
                    self.get_logger().info(f'dock {d.a.name}_{b.name}: {to.value}')
            out = proc.outcome
            if out is None:
                twist = Twist()
                twist.linear.x, twist.linear.y, twist.angular.z = cmd.vx, cmd.vy, cmd.wz
                b.cmd_pub.publish(twist)
                self._dock_feedback(d)
                return
        b.cmd_pub.publish(Twist())
        d.future.set_result(out)

    @staticmethod
    def _moved_since(m: _Member, stamp_s: float) -> Pose2D:
        """robot ``m``'s odometry motion (in its frame at ``stamp_s``) from ``stamp_s`` until now."""
        moved = m.odom_history.moved_since(stamp_s)
        return moved if moved is not None else Pose2D()

    # Coupled pair ------------------------------------------------------------------------------
    def _watch_gyro(self, m: _Member) -> None:
        """Follow robot ``m``'s z gyro from now on: the heading rate of the pair it will be robot_a
        of; its bias is learned whenever it stands (through the whole dock)."""
        if m.gyro is None and self.pair_gyro:
            m.gyro = GyroFeed(self, m.name, self.group)

    async def _couple(self, d: _Docking):
        """Latched: the pair becomes a robot with its own bridge (omnifleet_ros/pair_bridge.py);
        the navigate server that hosts robot_a serves /<pair>/navigate_waypoints from
        /fleet/couplings on; the dock succeeds once that server is visible."""
        a, b = d.a, d.b
        name = coupled_name(a.name, b.name)
        status = d.procedure.status
        relative = d.procedure.sequence.estimate or d.geometry.docked_offset
        body = CoupledBody.from_relative(relative, DEFAULT_ROBOT)
        bridge = PairBridge(self, name, a, b, body, float(self.pwm_dead_zone),
                            self.pose_topic != self.odom_topic, self._fresh, self.pose_timeout_s,
                            self.group)
        self.pairs[name] = _Pair(name, a, b, d.geometry, body, d.procedure, bridge)
        a.busy = b.busy = name
        self._publish_couplings()
        if self._reseeds():         # made now: discovered long before the undock needs them
            for m in (a, b):
                if m.seed_pub is None:
                    m.seed_pub = qos.publisher(self, PoseWithCovarianceStamped,
                                               f'/{m.name}/set_odometry', 'set_odometry')
        nav = ActionClient(self, NavigateWaypoints, f'/{name}/navigate_waypoints',
                           callback_group=self.group, **ACTION_QOS)
        for _ in range(100):
            if nav.server_is_ready():
                break
            await self._wait(0.05)
        if nav.server_is_ready():
            await self._wait(0.25)          # its first poses (the bridge publishes at the tick rate)
        else:
            self.get_logger().warning(f'{name}: no navigate server serves /{name}/navigate_waypoints '
                                      f'within 5 s (is one hosting {a.name} running?)')
        nav.destroy()
        result = self._dock_result(d.goal_handle, d, DockError.NONE, '', status, name)
        gyro = (f'; {a.name}\'s gyro bias {a.gyro.bias.bias_rad_s * 1e3:+.3f} mrad/s +- '
                f'{a.gyro.bias.sigma_rad_s * 1e3:.3f}' if bridge.gyro_live else
                f'; no gyro of {a.name}: heading from the wheels')
        self.get_logger().info(f'{name}: coupled (robot_b at {relative.x:+.4f}, {relative.y:+.4f} m, '
                               f'{math.degrees(relative.theta):+.3f} deg from robot_a; '
                               f'{status.retry} retries{gyro})')
        return result

    # Undock --------------------------------------------------------------------------------------
    def _on_undock_goal(self, goal) -> GoalResponse:
        reason = guarded(check_undock_request, goal.coupled_name, goal.separation_m,
                         list(self.pairs))
        if reason is not None:
            return self._reject(self.undock_reject, '/fleet/undock', goal, reason)
        return GoalResponse.ACCEPT

    def _undock_feedback(self, gh, state: str, pair: _Pair) -> None:
        fb = Undock.Feedback()
        fb.state = state
        if pair.a.pose is not None and pair.b.pose is not None:
            gap = pair.a.pose.distance_to(pair.b.pose) - pair.geometry.contact_distance_m
            fb.separation_m = float(max(0.0, gap))
        gh.publish_feedback(fb)

    async def _execute_undock(self, gh):
        goal = gh.request
        result = Undock.Result()
        pair = self.pairs.get(goal.coupled_name)
        if pair is None:
            result.error_code, result.error_msg = Undock.Result.INVALID_GOAL, 'pair already undocked'
            gh.abort()
            return result
        a, b = pair.a, pair.b
        goal_id = goal_id_hex(gh)
        refused = await self._claim([a.name, b.name], Mode.UNDOCKING, goal_id, [b.name, a.name])
        if refused:
            result.error_code, result.error_msg = Undock.Result.RELEASE_FAILED, refused
            gh.abort()
            return result
        try:
            return await self._undock(gh, goal, pair, result)
        finally:
            if pair.name in self.pairs:       # the latch did not open: still coupled
                await self._claim([a.name, b.name], Mode.COUPLED, goal_id, [b.name, a.name],
                                  pair.name)
            else:
                await self._claim([a.name, b.name], Mode.IDLE, goal_id)

    async def _undock(self, gh, goal, pair: _Pair, result):
        proc = pair.procedure
        proc.release()
        pair.bridge.stop()              # the pair stops; its navigate server's goal ends released
        self._undock_feedback(gh, 'releasing', pair)
        answer = await pair.b.latch_client.call_async(SetBool.Request(data=False))
        proc.released(answer.success, answer.message)
        if proc.stage is Stage.LATCHED:
            pair.bridge.forwarding = True   # still latched: still a robot
            result.error_code, result.error_msg = Undock.Result.RELEASE_FAILED, answer.message
            gh.abort()
            return result
        # The latch is open: the pair is no longer one body.
        seeds = pair.body.member_poses(pair.bridge.pose)     # where the pair's pose puts them
        pair.bridge.destroy()
        del self.pairs[pair.name]
        self._publish_couplings()
        a, b = pair.a, pair.b
        a.busy = b.busy = 'undocking'
        try:
            if self._reseeds():
                await self._reseed(pair.name, [(a, seeds[0]), (b, seeds[1])])
            self._undock_feedback(gh, 'separating', pair)
            ux, uy = pair.geometry.outward
            c, s = math.cos(a.pose.theta), math.sin(a.pose.theta)
            sep = goal.separation_m
            target = Pose2D(b.pose.x + sep * (c * ux - s * uy), b.pose.y + sep * (s * ux + c * uy),
                            b.pose.theta)
            nav_goal = NavigateWaypoints.Goal()
            nav_goal.waypoints = [pose_to_waypoint(target)]
            nav_goal.max_speed_mps = 0.1
            nav_goal.position_tolerance_m = 0.01
            nav_goal.heading_tolerance_rad = 0.05
            nav_goal.commander = DOCKER
            for _ in range(10):       # its navigate server may not have seen the release yet
                handle = await b.nav.send_goal_async(nav_goal)
                if handle.accepted:
                    break
                await self._wait(0.2)
            response = await handle.get_result_async() if handle.accepted else None
            proc.separated(response is not None and response.status == GoalStatus.STATUS_SUCCEEDED,
                           response.result.error_msg if response else 'goal rejected')
            if proc.stage is not Stage.UNDOCKED:
                result.error_code = Undock.Result.RELEASE_FAILED
                result.error_msg = proc.outcome.message
                gh.abort()
                return result
            self._undock_feedback(gh, 'done', pair)
            result.error_code = Undock.Result.NONE
            gh.succeed()
            self.get_logger().info(f'{pair.name}: undocked; {a.name} and {b.name} are single robots')
            return result
        finally:
            a.busy = b.busy = ''

    def _reseeds(self) -> bool:
        """Whether an undock re-seeds the members' odometry: when their poses are their odometry
        (module docstring)."""
        return self.pose_topic == self.odom_topic

    async def _reseed(self, pair: str, seeds: list[tuple[_Member, Pose2D]]) -> None:
        """Re-seed each member's odometry at its pose (odom frame) and wait, up to RESEED_WAIT_S,
        until its odometry reports it; a member whose odometry does not is logged, and the undock
        goes on (on its drifted odometry, as without a re-seed)."""
        stamp = self.get_clock().now().to_msg()
        for m, pose in seeds:
            drift = m.odom.distance_to(pose) if m.odom is not None else math.nan
            self.get_logger().info(
                f'{pair}: re-seeding {m.name}\'s odometry where the pair puts it: '
                f'({pose.x:.4f}, {pose.y:.4f}, {pose.theta:.4f}), {drift * 1000:.1f} mm from its own')
            m.seed_pub.publish(odometry_seed(f'{m.name}/odom', pose, stamp))

        def pending() -> list[str]:
            return [m.name for m, pose in seeds if m.odom is None
                    or m.odom.distance_to(pose) > RESEED_TOLERANCE_M
                    or abs(math.remainder(m.odom.theta - pose.theta, math.tau)) > RESEED_TOLERANCE_RAD]
        for _ in range(int(RESEED_WAIT_S / 0.05)):
            if not pending():
                return
            await self._wait(0.05)
        for name in pending():
            self.get_logger().warning(
                f'{pair}: {name}\'s odometry did not take its re-seed within {RESEED_WAIT_S:g} s '
                f'(its bridge logs why: /{name}/set_odometry); it goes on from its own odometry')

    def _publish_couplings(self) -> None:
        msg = Couplings(stamp=self.get_clock().now().to_msg())
        for pair in self.pairs.values():
            rel = pair.body.offset_b.relative_to(pair.body.offset_a)
            msg.pairs.append(Coupling(name=pair.name, robot_a=pair.a.name, robot_b=pair.b.name,
                                      b_in_a_x_m=float(rel.x), b_in_a_y_m=float(rel.y),
                                      b_in_a_theta_rad=float(rel.theta),
                                      footprint_radius_m=float(pair.body.footprint_radius_m)))
        self.couplings_pub.publish(msg)

    # Timer ---------------------------------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        for m in self.members.values():
            if m.gyro is not None:
                m.gyro.tick(now, m.wheel_angles)
        for d in list(self.dockings.values()):
            self._dock_tick(d, now)
        for pair in list(self.pairs.values()):
            pair.bridge.tick()
        self._publish_pair_frames()

    def _publish_pair_frames(self) -> None:
        frames = TFMessage()
        for pair in self.pairs.values():
            if pair.a.odom is None:
                continue
            offset = pair.body.pair_pose_from_a(Pose2D())      # the pair's frame in robot_a's
            sec, nanosec = seconds_to_stamp(pair.a.odom_inbox.stamp_s)
            frames.transforms.append(transform_stamped(
                f'{pair.a.name}/base_link', f'{pair.name}/base_link', sec, nanosec,
                planar_transform(offset.x, offset.y, offset.theta)))
        if frames.transforms:
            self.tf_pub.publish(frames)

    def _statuses(self):
        out = []
        for d in self.dockings.values():
            retry, stage = d.procedure.status.retry, d.procedure.stage.value
            values = {'robot_a': d.a.name, 'stage': stage, 'retry': retry}
            if not (self._fresh(d.a) and self._fresh(d.b)):
                level, text = ERROR, f'docking to {d.a.name} ({stage}): a pose is stale'
            elif retry:
                level, text = WARN, f'docking to {d.a.name} ({stage}), retry {retry}'
            else:
                level, text = OK, f'docking to {d.a.name} ({stage})'
            out.append(status(self, 'dock_coordinator', 'dock', level, text, d.b.name, values))
        for pair in self.pairs.values():
            fresh = self._fresh(pair.a) and self._fresh(pair.b)
            values = {'robot_a': pair.a.name, 'robot_b': pair.b.name, **pair.bridge.status_values()}
            text = 'latched, ' + ('driven' if values['driven'] == 'yes' else 'standing')
            out.append(status(self, 'dock_coordinator', 'pair', OK if fresh else ERROR,
                              text if fresh else 'a member\'s pose is stale', pair.name, values))
        values = {'docking': ', '.join(f'{d.b.name}->{d.a.name}: {d.procedure.stage.value}'
                                       for d in self.dockings.values()) or 'none',
                  'pairs': ', '.join(self.pairs) or 'none',
                  'last_failure': self.last_failure or 'none'}
        level, text = (WARN, f'last dock failed: {self.last_failure}') if self.last_failure else (
            OK, f'{len(self.dockings)} docking, {len(self.pairs)} latched')
        out.append(status(self, 'dock_coordinator', 'docks', level, text, '', values))
        return out

    def shutdown_hook(self) -> None:
        for m in self.members.values():
            if m.busy:
                m.cmd_pub.publish(Twist())


def _stamp_s(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def main(argv=None) -> int:
    return run_node(DockCoordinator, argv, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
