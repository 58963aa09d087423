"""navigate_server: the per-robot ``navigate_waypoints`` action server.

For each robot (relative to its namespace): serves ``navigate_waypoints``
(omnifleet_interfaces/action/NavigateWaypoints), reads the pose on ``odom`` (parameter pose_topic,
nav_msgs/Odometry; a fused pose topic such as ``localization/pose`` is brought forward to the newest
``odom`` by the motion odometry measured since its stamp), runs the chosen controller at 20 Hz with each tick's measured dt and publishes
``cmd_vel`` (geometry_msgs/Twist, body frame). Feedback at feedback_rate_hz (10 Hz) while driving. Goals are validated in the goal
callback; a rejected goal's reason is published on ``navigate_waypoints/rejections``
(omnifleet_interfaces/GoalRejection) because a ROS 2 goal response carries none. A new goal preempts
the running one (which ends aborted with error_code PREEMPTED); cancel stops the robot; a pose older
than pose_hold_s (0.2 s) holds the robot (zero cmd_vel, the goal goes on when poses return: it never
drives on a pose that old), one older than pose_timeout_s stops the robot and aborts the goal
(POSE_STALE); a fused pose more than pose_lag_limit_s (1 s) behind the odometry (by their stamps)
holds the robot the same way, and aborts the goal when that lasts pose_timeout_s; and a goal is
refused while
the control tick finds the pose stale (not for the wait of poses queued behind a burst of goals).
Each tick tells the controller the loop's round trip (omnifleet_core.control.delay: twice the age
of the reading the pose stands for, peak-held): on a loaded machine the tracker slows down and
softens its feedback rather than oscillate (the goal's summary line says how far it slowed).
One process can host many robots (parameter ``robots``), all stepped by one timer.

A latched pair is a robot: while ``/fleet/couplings`` lists a pair whose robot_a this process hosts,
it serves ``/<pair>/navigate_waypoints`` the same way, following ``/<pair>/odom`` and publishing
``/<pair>/cmd_vel``, which the pair's bridge (dock_coordinator) turns into its members' commands; the
members' own servers refuse goals meanwhile. Released, the pair's server goes (a running goal ends
PREEMPTED).

One commander per robot: while the fleet planner publishes the robots' modes (``/fleet/robot_modes``,
see docs/commanders.md), a goal whose ``commander`` is not the owner of its robot's mode is rejected
with the mode as the reason (e.g. a user's direct goal while the fleet moves the robot or while it
docks), and a running goal of a commander that lost the robot is stopped (PREEMPTED). An idle robot,
or any robot while no fleet planner publishes the modes, takes goals from anyone.

Diagnostics on /diagnostics (1 Hz, and at
once when a robot's pose goes stale or returns): per robot the goal state and the pose's age (ERROR
while the pose is stale, WARN after a goal that failed).
"""
from __future__ import annotations

import functools
import math
import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import NavigateWaypoints
from omnifleet_interfaces.msg import Couplings, GoalRejection, RobotModes
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from std_msgs.msg import Bool

from omnifleet_core.control import controller_names, make_controller
from omnifleet_core.control.delay import LoopDelay
from omnifleet_core.geometry import Pose2D
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_core.validation import check_name, check_navigate_goal, guarded, require_parameters
from omnifleet_ros.hosted_robots import declare_robots
from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros.conversions import waypoint_to_pose
from omnifleet_ros.diagnostics import ERROR, OK, WARN, Diagnostics, status
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.pose_inbox import OdometryHistory, PoseInbox
from omnifleet_ros.robot_modes import MODES_TOPIC, modes_from_msg
from omnifleet_ros.waypoint_run import FEEDBACK_RATE_HZ, WaypointRun
from omnifleet_ros import qos
from omnifleet_ros.qos import ACTION_QOS

Result = NavigateWaypoints.Result
# Where the server's numeric parameters are correct: (low, high, unit[, low excluded]).
ODOM_HISTORY = 64      # odometry messages kept to bring a late fused pose forward (1.3 s at 50 Hz)
PARAMETER_RANGES = {'control_rate_hz': (1.0, 200.0, 'Hz'), 'feedback_rate_hz': (0.1, 200.0, 'Hz'),
                    'pose_timeout_s': (0.0, 60.0, 's', True),
                    'pose_lag_limit_s': (0.0, 1.2, 's', True),     # within ODOM_HISTORY's 1.28 s
                    'pose_hold_s': (0.0, 60.0, 's', True),
                    'drive_motor_time_constant_s': (0.0, 1.0, 's'), 'drive_pwm_dead_zone': (0.0, 0.5, '')}


def validate_goal(goal, params: RobotParams, controllers: list[str]) -> str | None:
    """The reason a NavigateWaypoints goal is invalid, naming the field and its range, or None when
    it is valid (omnifleet_core.validation.check_navigate_goal: inside the workspace, below what the
    wheels allow, finite, sane sizes)."""
    if len(goal.waypoints) > NavigateWaypoints.Goal.MAX_WAYPOINTS:   # before touching them all
        waypoints = goal.waypoints
    else:
        waypoints = [(w.x, w.y, w.theta) for w in goal.waypoints]
    return check_navigate_goal(waypoints, goal.max_speed_mps, goal.position_tolerance_m,
                               goal.heading_tolerance_rad, goal.controller, goal.earliest_arrival_s,
                               params.max_linear_speed_m_s, controllers,
                               NavigateWaypoints.Goal.MAX_WAYPOINTS)


class _Robot:
    def __init__(self, name: str):
        self.name = name
        self.inbox = PoseInbox()      # the newest pose, taken and decoded when read
        self.run: WaypointRun | None = None
        self.cmd_pub = None
        self.reject_pub = None
        self.server = None
        self.action_name = ''
        self.controllers: dict = {}
        self.latched = False          # docked (its latch engaged): goals go to the pair's server
        self.pair = ''                # the latched pair it is a member of (/fleet/couplings)
        self.mode = None              # its RobotMode from /fleet/robot_modes (None: not published)
        self.commander = ''           # the commander of the running goal
        self.pose_stale = True        # as last reported on /diagnostics
        self.last_outcome = ''        # how the last goal ended ('' = none yet)
        self.last_failed = False
        self.odom: OdometryHistory | None = None   # with a fused pose topic: the odometry's last 1.3 s
        self._forward_key = None
        self._forward: Pose2D | None = None
        self._lag = 0.0
        self.behind_since = math.nan  # monotonic time since which the pose lags beyond the limit
        self.loop_delay = LoopDelay()   # the control loop's round trip, from the poses' ages
        self.is_pair = False          # a latched pair (served while latched, from /fleet/couplings)
        self.subscriptions: list = []
        self.polled: list = []        # its pose streams (pose_inbox.PolledSubscription)

    @property
    def pose(self) -> Pose2D | None:
        """The newest pose. With a pose topic other than the odometry (a fused pose), brought
        forward by the motion the odometry measured since the pose's stamp: a localization that
        publishes late (a loaded machine: 0.4 s behind its odometry in an 8-robot shift at load 10)
        must not be steered by as if it were where the robot is now (the tracker then oscillated
        and the robots hit the racks)."""
        pose = self.inbox.pose
        if pose is None or self.odom is None:
            return pose
        self._bring_forward()
        return self._forward

    @property
    def pose_lag_s(self) -> float:
        """How far the pose's stamp is behind the newest odometry's [s] (0 without a separate
        odometry, or before either arrived)."""
        if self.odom is None or self.inbox.pose is None:
            return 0.0
        self._bring_forward()
        return self._lag

    def _bring_forward(self) -> None:
        key = (self.inbox.count, self.odom.count)
        if key != self._forward_key:
            pose, stamp = self.inbox.pose, self.inbox.stamp_s
            moved = self.odom.moved_since(stamp)
            newest = self.odom.newest_stamp_s
            self._forward_key = key
            self._forward = pose if moved is None else pose.compose(moved)
            self._lag = newest - stamp if moved is not None and math.isfinite(newest) else 0.0
            if moved is None and len(self.odom) and math.isfinite(newest) and newest > stamp:
                self._lag = math.inf        # older than every odometry message kept

    @property
    def reading_stamp_s(self) -> float:
        """The stamp [s, ROS clock] of the newest reading the pose stands for: the odometry's it
        was brought forward to, else its own; nan before the first."""
        lag = self.pose_lag_s
        return self.inbox.stamp_s + (lag if math.isfinite(lag) else 0.0)

    @property
    def pose_time(self) -> float:
        """When the newest pose arrived [s, monotonic]."""
        return self.inbox.received_s


class NavigateServer(Node):
    def __init__(self):
        super().__init__('navigate_server')
        robots, single = declare_robots(self, 'robots served by this process; empty = this namespace')
        pose_topic = self.declare_parameter(
            'pose_topic', 'odom',
            ParameterDescriptor(description='nav_msgs/Odometry topic the controller follows')).value
        self.controllers = controller_names()
        default = 'tracker' if 'tracker' in self.controllers else 'seed'
        self.default_controller = self.declare_parameter(
            'default_controller', default,
            ParameterDescriptor(description=f'controller when a goal names none ({self.controllers})')
        ).value
        if self.default_controller not in self.controllers:
            raise ValueError(f'default_controller: unknown {self.default_controller!r}; '
                             f'known: {self.controllers}')
        # The drive's nominal non-idealities, for the tracker's lag and dead-zone compensation. By
        # default the robot's closed loop through its firmware's PID (RobotParams.drive_lag_s,
        # drive_dead_zone: 45 ms, 0), which a real robot and --sim-serial have; the launcher gives the
        # mock bridge's open-loop plant its noise profile's figures.
        self.drive_options = {
            'motor_time_constant_s': self.declare_parameter(
                'drive_motor_time_constant_s', float(DEFAULT_ROBOT.drive_lag_s),
                ParameterDescriptor(description='motor lag the tracker compensates [s]')).value,
            'pwm_dead_zone': self.declare_parameter(
                'drive_pwm_dead_zone', float(DEFAULT_ROBOT.drive_dead_zone),
                ParameterDescriptor(description='PWM dead zone fraction the tracker inverts')).value,
        }
        rate = self.declare_parameter('control_rate_hz', 20.0).value
        self.feedback_rate_hz = self.declare_parameter(
            'feedback_rate_hz', FEEDBACK_RATE_HZ,
            ParameterDescriptor(description='navigate feedback of a running goal [Hz]')).value
        self.pose_timeout_s = self.declare_parameter(
            'pose_timeout_s', 0.5,
            ParameterDescriptor(description='stop and abort when the pose is older than this [s]')
        ).value
        self.pose_hold_s = self.declare_parameter(
            'pose_hold_s', 0.2,
            ParameterDescriptor(description='hold the robot (zero cmd_vel) while the pose is older '
                                            'than this; at most pose_timeout_s [s]')
        ).value
        self.pose_lag_limit_s = self.declare_parameter(
            'pose_lag_limit_s', 1.0,
            ParameterDescriptor(description='a fused pose is brought forward on the odometry up to '
                                            'this far behind it; further behind, the robot is held '
                                            '(and the goal aborted after pose_timeout_s) [s]')
        ).value
        require_parameters({'control_rate_hz': rate, 'feedback_rate_hz': self.feedback_rate_hz,
                            'pose_timeout_s': self.pose_timeout_s,
                            'pose_hold_s': self.pose_hold_s, 'pose_lag_limit_s': self.pose_lag_limit_s,
                            **{f'drive_{k}': v for k, v in self.drive_options.items()}},
                           PARAMETER_RANGES)
        self.params = DEFAULT_ROBOT
        self.robots: list[_Robot] = []
        for name in robots:
            self.robots.append(self._serve(name, '' if single else f'{name}/', pose_topic))
        self.pairs: dict[str, _Robot] = {}     # latched pairs whose robot_a is hosted here
        # A pair's robot_a carries no latch sensor: it learns that it is latched from the couplings.
        qos.subscription(self, Couplings, '/fleet/couplings', 'couplings', 'follower',
                         self._on_couplings)
        qos.subscription(self, RobotModes, MODES_TOPIC, 'robot_modes', 'follower', self._on_modes)
        self.create_timer(1.0 / rate, self._tick)
        self.diagnostics = Diagnostics(self, self._statuses)

    def _serve(self, name: str, prefix: str, pose_topic: str, pair: bool = False) -> _Robot:
        """A robot's (or a latched pair's) server, publishers and subscriptions under ``prefix``."""
        robot = _Robot(name)
        robot.is_pair = pair
        robot.action_name = (prefix if prefix.startswith('/') else
                             f'{self.get_namespace().rstrip("/")}/{prefix}') + 'navigate_waypoints'
        robot.cmd_pub = qos.publisher(self, Twist, f'{prefix}cmd_vel', 'cmd_vel')
        robot.reject_pub = qos.publisher(self, GoalRejection,
                                         f'{prefix}navigate_waypoints/rejections',
                                         'navigate_rejections')
        # Polled: a 50 Hz pose stream is taken when read (each control tick), as bytes with the
        # middleware's arrival times, and the newest pose decoded once per tick; its reader keeps
        # the newest only (one take per tick, not the 2-3 messages since the last).
        robot.polled.append(robot.inbox.follow(qos.polled_subscription(
            self, Odometry, f'{prefix}{pose_topic}', qos.pose_key(pose_topic), 'follower')))
        if pose_topic != 'odom':
            robot.odom = OdometryHistory(ODOM_HISTORY)
            robot.polled.append(robot.odom.follow(qos.polled_subscription(
                self, Odometry, f'{prefix}odom', 'odom', 'history')))
        if not pair:
            robot.subscriptions.append(qos.subscription(
                self, Bool, f'{prefix}latch_engaged', 'latch_engaged', 'follower',
                lambda msg, r=robot: setattr(r, 'latched', bool(msg.data))))
        robot.server = ActionServer(
            self, NavigateWaypoints, f'{prefix}navigate_waypoints',
            execute_callback=functools.partial(self._execute, robot),
            goal_callback=lambda goal, r=robot: self._on_goal(r, goal),
            handle_accepted_callback=lambda gh, r=robot: self._on_accepted(r, gh),
            cancel_callback=lambda _gh: CancelResponse.ACCEPT, **ACTION_QOS)
        return robot

    def _unserve(self, robot: _Robot) -> None:
        if robot.run is not None and not robot.run.finished:
            self._finish(robot, Result.PREEMPTED, f'{robot.name} was released: pair stopped',
                         'abort')
        robot.server.destroy()
        for sub in robot.subscriptions:
            self.destroy_subscription(sub)
        for sub in robot.polled:
            sub.destroy()
        self.destroy_publisher(robot.cmd_pub)
        self.destroy_publisher(robot.reject_pub)
        self.robots.remove(robot)

    # Callbacks -----------------------------------------------------------------------------------
    def _on_couplings(self, msg: Couplings) -> None:
        members = {m: c.name for c in msg.pairs for m in (c.robot_a, c.robot_b)}
        for robot in self.robots:
            robot.pair = members.get(robot.name, '')
            if robot.pair and robot.run is not None and not robot.run.finished:
                self._finish(robot, Result.PREEMPTED, f'latched in {robot.pair}: robot stopped',
                             'abort')
        # A latched pair is a robot: served here when its robot_a is, on the pose its bridge
        # (dock_coordinator) publishes on /<pair>/odom from the members' sensors.
        hosted = {r.name for r in self.robots if not r.is_pair}
        latched = {c.name for c in msg.pairs if c.robot_a in hosted}
        for name in [n for n in self.pairs if n not in latched]:
            self._unserve(self.pairs.pop(name))
        for name in sorted(latched - set(self.pairs)):
            self.pairs[name] = self._serve(name, f'/{name}/', 'odom', pair=True)
            self.robots.append(self.pairs[name])
            self.get_logger().info(f'{name}: latched, serving /{name}/navigate_waypoints')

    def _on_modes(self, msg: RobotModes) -> None:
        modes = modes_from_msg(msg)
        for robot in self.robots:
            robot.mode = modes.get(robot.name)
            run = robot.run
            if robot.mode is not None and run is not None and not run.finished:
                refused = robot.mode.refuses(robot.commander)
                if refused:
                    self._finish(robot, Result.PREEMPTED, f'preempted: {refused}', 'abort')

    def _refused_by_mode(self, robot: _Robot, commander: str) -> str | None:
        """Why the robot's mode refuses ``commander``, or None; no fleet planner publishing the modes
        (a single-robot launch, or the planner is gone): None, as without a fleet."""
        if robot.mode is None or self.count_publishers(MODES_TOPIC) == 0:
            return None
        return robot.mode.refuses(commander)

    def _on_goal(self, robot: _Robot, goal) -> GoalResponse:
        reason = guarded(validate_goal, goal, self.params, self.controllers)
        if reason is None and (robot.latched or robot.pair):
            pair = f'/{robot.pair}/navigate_waypoints' if robot.pair else (
                'the coupled navigate_waypoints server (the Dock result\'s coupled_name)')
            reason = (f'{robot.name} is latched to another robot: send the pair\'s goals to '
                      f'{pair}, or undock first')
        if reason is None and goal.commander:     # '' = a user; else a node's name
            reason = check_name(goal.commander, 'commander')
        if reason is None:
            reason = self._refused_by_mode(robot, goal.commander)
        # Stale only if the last control tick found it stale too and no pose came since: a burst of
        # goals keeps this process busy, and the poses then wait in its queue behind the goals (their
        # age here is the backlog's, not the bridge's); a dead bridge is seen by the tick.
        if (reason is None and robot.pose_stale
                and time.monotonic() - robot.pose_time > self.pose_timeout_s):
            reason = (f'no pose for {robot.name} in the last {self.pose_timeout_s} s: '
                      f'is its bridge running?')
        if reason is None:
            return GoalResponse.ACCEPT
        self.get_logger().warning(f'{robot.name}: rejected a goal: {reason}')
        robot.reject_pub.publish(GoalRejection(goal_sha256=goal_fingerprint(goal),
                                               action_name=robot.action_name, reason=reason))
        return GoalResponse.REJECT

    def _on_accepted(self, robot: _Robot, goal_handle) -> None:
        if robot.run is not None and not robot.run.finished:
            self._finish(robot, Result.PREEMPTED, 'preempted by a newer goal', 'abort')
        goal_handle.execute()

    async def _execute(self, robot: _Robot, goal_handle):
        goal = goal_handle.request
        name = goal.controller or self.default_controller
        # One controller of each kind per robot, kept across goals: the tracker's on-line drive
        # identification (lag, dead zone, wheel gains) then carries over from goal to goal.
        controller = robot.controllers.get(name)
        if controller is None:
            options = {}
            if name == 'tracker':
                # A pair: the lag is its members'; the dead zone is compensated per member wheel by
                # the pair's bridge; gain adaptation and drive identification model one robot's
                # three wheels, so they are off.
                options = dict(self.drive_options, pwm_dead_zone=0.0, adapt_wheel_gains=False,
                               identify_drive=False) if robot.is_pair else self.drive_options
            controller = robot.controllers[name] = make_controller(name, self.params, **options)
        pose = robot.pose
        waypoints = [waypoint_to_pose(w) for w in goal.waypoints]
        run, length = WaypointRun.start(goal_handle, controller, goal, pose, waypoints,
                                        self.feedback_rate_hz)
        robot.run = run
        robot.commander = goal.commander
        self.get_logger().info(f'{robot.name}: following {len(waypoints)} waypoints '
                               f'({length:.2f} m) with {controller.name}')
        return await run.future

    # Control loop --------------------------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        ros_now = self.get_clock().now().nanoseconds * 1e-9
        changed = False
        for robot in self.robots:
            stale = now - robot.pose_time > self.pose_timeout_s
            changed |= stale != robot.pose_stale
            robot.pose_stale = stale
        if changed:
            self.diagnostics.publish()
        for robot in self.robots:
            if robot.pose_lag_s > self.pose_lag_limit_s:
                if not math.isfinite(robot.behind_since):
                    robot.behind_since = now
            else:
                robot.behind_since = math.nan
            run = robot.run
            if run is None or run.finished:
                continue
            gh = run.goal_handle
            if gh.is_cancel_requested:
                self._finish(robot, Result.CANCELED, 'canceled', 'canceled')
                continue
            if now - robot.pose_time > self.pose_timeout_s:
                self._finish(robot, Result.POSE_STALE,
                             f'no pose for {now - robot.pose_time:.2f} s (limit '
                             f'{self.pose_timeout_s} s): robot stopped', 'abort')
                continue
            late = run.timed_out(now, robot.pose)
            if late:
                self._finish(robot, Result.TIMEOUT, f'{late}: robot stopped', 'abort')
                continue
            if math.isfinite(robot.behind_since):
                # A pose that arrives but describes the robot long ago (a localization working
                # through a backlog): too old to bring forward safely. Held; aborted if it lasts.
                lag = robot.pose_lag_s
                if now - robot.behind_since > self.pose_timeout_s:
                    lag_text = f'{lag:.2f} s' if math.isfinite(lag) else 'more than 1.3 s'
                    self._finish(robot, Result.POSE_STALE,
                                 f'the pose was {lag_text} behind the odometry for '
                                 f'{now - robot.behind_since:.2f} s (limit {self.pose_timeout_s} '
                                 f's): robot stopped', 'abort')
                    continue
            if (now - robot.pose_time > min(self.pose_hold_s, self.pose_timeout_s)
                    or math.isfinite(robot.behind_since)):
                # Not yet stale enough to give up, too old to steer by: stand still until a pose
                # comes (a starved bridge or localization; the bridge would hold the last command).
                run.holds += 1
                robot.cmd_pub.publish(Twist())
                continue
            ignored = robot.loop_delay.ignored
            age = ros_now - robot.reading_stamp_s
            delay = robot.loop_delay.update(age, now)
            if ignored == 0 and robot.loop_delay.ignored == 1:
                self.get_logger().warning(
                    f'{robot.name}: its pose\'s stamp is {age:.3g} s '
                    f'behind this computer\'s clock (unstamped, or stamped on another clock): the '
                    f'control loop\'s delay is not measured from it')
            command, status = run.step(robot.pose, now, delay)
            if status.done:
                self._finish(robot, Result.NONE, '', 'succeed')
                continue
            twist = Twist()
            twist.linear.x, twist.linear.y, twist.angular.z = command.vx, command.vy, command.wz
            robot.cmd_pub.publish(twist)
            if run.feedback_due(now):
                gh.publish_feedback(run.feedback(robot.pose, status))

    def _finish(self, robot: _Robot, code: int, message: str, transition: str) -> None:
        run = robot.run
        robot.cmd_pub.publish(Twist())
        result = run.result(code, message, robot.pose)
        held = f', held {run.holds} tick(s) on an old pose' if run.holds else ''
        if run.min_delay_scale < 1:
            held += (f', slowed to {run.min_delay_scale * 100:.0f} % for a loop delay of up to '
                     f'{run.max_delay:.2f} s')
        summary = (f'{robot.name}: goal ended: {message or "arrived"} (max deviation '
                   f'{result.max_deviation_m * 1000:.1f} mm, {result.duration_s:.1f} s{held})')
        # rclpy forbids one logging call site with two severities: two call sites.
        if code == Result.NONE:
            self.get_logger().info(summary)
        else:
            self.get_logger().warning(summary)
        robot.last_outcome = message or 'arrived'
        robot.last_failed = code not in (Result.NONE, Result.CANCELED, Result.PREEMPTED)
        run.end(transition, result)

    def _statuses(self):
        now = time.monotonic()
        out = []
        for robot in self.robots:
            run = robot.run
            age = now - robot.pose_time
            goal = 'active' if run is not None and not run.finished else 'idle'
            values = {'goal': goal, 'last_outcome': robot.last_outcome or 'none',
                      'pose_age_s': f'{age:.2f}' if math.isfinite(age) else 'never',
                      'pose_timeout_s': self.pose_timeout_s, 'latched_in': robot.pair or 'none',
                      'loop_delay_s': f'{robot.loop_delay.value_s:.3f}'}
            if age > self.pose_timeout_s:
                level, text = ERROR, ('no pose yet' if not math.isfinite(age) else
                                      f'pose stale ({age:.1f} s): goals refused')
            elif robot.last_failed:
                level, text = WARN, f'{goal}; last goal failed: {robot.last_outcome}'
            else:
                level, text = OK, goal
            out.append(status(self, 'navigate_server', 'goal', level, text, robot.name, values))
        return out

    def shutdown_hook(self) -> None:
        for robot in self.robots:
            robot.cmd_pub.publish(Twist())
            if robot.run is not None and not robot.run.finished:
                self._finish(robot, Result.SHUTDOWN, 'server shutting down: robot stopped', 'abort')


def main(argv=None) -> int:
    return run_node(NavigateServer, argv, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
