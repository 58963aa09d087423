"""mock_bridge: the simulated world as a node (omnifleet_core/sim/world.py), standing in for the robots.

Each robot it hosts is driven one of two ways (parameter ``serial_links``): in-process, this node
hosting its bridge (omnifleet_ros.bridge.RobotBridge over the simulated driver of
omnifleet_core/sim/driver.py: cmd_vel, odom, wheel_states, imu, latch, latch_engaged, its TF, built by
the same code as on hardware), or through a pty at its link path behind which a simulated STM32 runs
the firmware's own C (omnifleet_core/sim/mcu.py; all of this world's boards in one thread), a
``bridge`` process with the serial driver on that pty being its bridge. Either way it is the same
world: its contacts, its latch and dock sensor, its ground truth.

Topics, per robot (relative to the robot's namespace):
  cmd_vel       in   geometry_msgs/Twist     body-frame twist [m/s, rad/s]; stale after cmd_timeout_s
                                             (of real time, checked at every plant chunk)
  odom          out  nav_msgs/Odometry       wheel odometry from the simulated encoder counts
                                             (frame <robot>/odom, child <robot>/base_link)
  wheel_states  out  sensor_msgs/JointState  wheel angles [rad] and speeds [rad/s] from the counts
  ground_truth  out  nav_msgs/Odometry       the simulator's true pose, map frame (simulation only:
                                             for evaluation and tests, never for control)
  imu           out  sensor_msgs/Imu         simulated z gyro (sim/sensors.py): the mean yaw rate
                                             [rad/s] over the gyro samples since the last message,
                                             stamped with the tick; bias and noise of the profile
  fiducials     out  omnifleet_interfaces/FiducialSighting  floor codes seen by the simulated
                                             camera, stamped at the camera frame, sent when they
                                             arrive (the profile's latency later)
  set_odometry  in   geometry_msgs/PoseWithCovarianceStamped  a re-seed of the odometry (the
                                             bridge's, omnifleet_ros.bridge: frame <robot>/odom)
  latch         srv  std_srvs/SetBool        docking latch (the bridge's): true = engage (arm),
                                             false = release
  latch_engaged out  std_msgs/Bool           the latch switch (the bridge's): on change and at 1 Hz
  latch_state   out  omnifleet_interfaces/LatchState  simulation diagnostics of the latch: the robot
                                             it faces, mode, bumps and their reasons, the pair's fight
  dock_sensor   out  geometry_msgs/PoseStamped  while armed, not engaged: the relative-pose sensor
                                             (IR/ToF beacon pair, 20 Hz, within 0.5 m, sigma 1 mm and
                                             0.2 deg): this robot's pose in the nearest robot's
                                             base_link frame (frame_id names it)
  robot_description out std_msgs/String (latched) the robot's URDF (omnifleet_core.description)
And for all hosted robots together: /tf (one tf2_msgs/TFMessage per step: each robot's
<robot>/odom -> <robot>/base_link from its odometry and its wheel joints, stamped like odom),
/tf_static (the sensor and latch links), /diagnostics (1 Hz: each in-process robot's bridge status
'<robot>/bridge: link', and 'mock_bridge: world').
For a robot behind a serial link this node publishes only what the world knows and a robot's own
electronics do not report: ground_truth, fiducials (a camera node's on a robot), dock_sensor (the dock
beacon pair, read while the MCU's latch actuator is on), latch_state (simulation diagnostics); the
latch's actuator is the MCU's output pin, its switch the MCU's input pin.
Docking in simulation: the two robots must be hosted by one mock_bridge process (one world). An armed
latch faces the nearest robot: LATERAL when on its +y side, LONGITUDINAL when behind it; at contact it
engages only inside the capture envelope (omnifleet_core/docking/latch.py), otherwise the robots bump
(this robot is pushed back 1 cm); once engaged the plant moves the pair rigidly (FleetPlant.couple).
One process can host many robots (parameter ``robots``), stepped together by one timer, which is how
this scales on a small machine. With ``robots`` empty it hosts one robot named by its namespace.

Collisions (omnifleet_core/sim/contacts.py): after every plant step (and the latches' update) the
robots' footprints are checked against the blocked cells and the edge of ``map`` (the fleet planner's
map file; without it, robots against each other only) and against each other. A contact that begins
is published on /sim/collisions (omnifleet_interfaces/Collision, transient local) and logged as a
warning ``collision: robot2 ran into blocked cell (1, 1) at (...) m, closing at ... m/s; robot2
stopped``; the robots involved stop where their footprints first touched, their motors stall, and a
cmd_vel that would push further into the contact is not obeyed (wheels held at zero) while one that
moves away is. A latched pair is no collision; a missed dock (the latch's bump) is one, of kind
DOCKING, answered by the latch's rebound.

Parameters: robots (string[]), serial_links (string[]: per robot the path of the pty symlink its
simulated MCU creates, '' = driven in-process; empty = all in-process), serial_faults (the links'
fault spec, omnifleet_core.sim.mcu.LinkFaults, e.g. "corrupt=0.01,drop=0.01"), initial_poses (double[], x, y, theta per robot, map frame), map
(file; '' = none), cell_size_m (of a .map file, 0.5), noise_profile, seed, publish_rate_hz (the plant's step:
commands taken, contacts checked, ground truth published; 50 Hz), odom_rate_hz (odom, wheel_states,
imu and the odometry's TF of the in-process robots, each reading covering the steps since the last,
as a serial bridge's odom_rate_hz folds its MCU's frames; default and at most publish_rate_hz), cmd_timeout_s, speed_scales (double[], live),
initial_odom_errors (double[], x, y, theta per robot: where each robot's odometry starts relative to
its true initial pose, map frame; a robot that starts mislocalized, e.g. to produce first-stage docking
errors). Without it the odom frame of each robot starts at its initial pose, so odom and map agree.

state_file (path; empty = none): the simulated world outlives this process, as the physical robots
outlive a crashed bridge. Every STATE_PERIOD_S, when anything changed, it writes each robot's true
pose, wheel angles (the encoders' cumulative counts) and odometry pose to it (atomically,
omnifleet_core.state_file; a fleet at rest writes nothing); a bridge started with an existing file
takes them from it instead of initial_poses (the launcher's restart): the robots stand where they
were at most STATE_PERIOD_S before it died (2 cm at 0.2 m/s; exactly, if they stood still), wheels at
rest, truth, odometry and encoder counts of one instant going on from there. Not kept: latches (a
restarted bridge has every latch released), noise states. (Not with serial links: the odometry of
those robots is their bridge's.)
"""
from __future__ import annotations

import math
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from omnifleet_interfaces.msg import LatchState
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from omnifleet_interfaces.msg import FiducialSighting as FiducialSightingMsg

from omnifleet_core.estimation.measurements import FiducialSighting
from omnifleet_core.docking import LatchEvent
from omnifleet_core.geometry import Pose2D
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sampling import RateDivider
from omnifleet_core.sim.driver import RealTimeStepper, SimDriver
from omnifleet_core.sim.mcu import BoardLoop, LinkFaults, SimulatedMcu
from omnifleet_core.sim.world import SimWorld
from omnifleet_core.state_file import read_state, write_state
from omnifleet_ros.bridge import RobotBridge
from omnifleet_ros.collisions import CollisionReporter, declare_map
from omnifleet_ros.conversions import frame_prefix, yaw_to_quaternion
from omnifleet_ros.diagnostics import OK, Diagnostics, status
from omnifleet_ros.hosted_robots import declare_initial_poses, declare_robots
from omnifleet_ros import qos
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.odometry_cdr import OdometryWriter
from omnifleet_ros.tf_publishing import RobotFrames

LISTENER_CHECK_S = 0.5      # how often each robot's publishers look for subscribers [s]
STATE_PERIOD_S = 0.1        # how often the state file is written while the world changes [s]


def _descriptor(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text)


class _Robot:
    """What the world publishes of one robot, and its bridge when it is driven in-process."""

    def __init__(self, node: Node, name: str, prefix: str, frame: str, link: str):
        self.name = name
        self.frame = frame
        self.link = link                     # '' = driven in-process, else its MCU's pty link
        self.driver: SimDriver | None = None
        self.bridge: RobotBridge | None = None
        self.truth_pub = qos.publisher(node, Odometry, f'{prefix}ground_truth', 'ground_truth')
        self.fiducial_pub = qos.publisher(node, FiducialSightingMsg, f'{prefix}fiducials', 'fiducials')
        self.latch_pub = qos.publisher(node, LatchState, f'{prefix}latch_state', 'latch_state')
        self.sensor_pub = qos.publisher(node, PoseStamped, f'{prefix}dock_sensor', 'dock_sensor')
        self.truth_writer = OdometryWriter('map', f'{frame}base_link')
        self.listened = lambda _pub: True
        self.check_listeners = lambda: None
        self.reported_latch = (False, False)     # (armed, engaged) as last on latch_state

    def drive(self, node: Node, driver: SimDriver, prefix: str) -> None:
        """Be this robot's bridge, over ``driver``. Topics nobody subscribes to are not built
        (checked every LISTENER_CHECK_S): in a large fleet the evaluation-only ground truth, the imu
        without localization, and so on."""
        self.driver = driver
        self.bridge = RobotBridge(node, driver, self.name, prefix, self.frame, DEFAULT_ROBOT,
                                  track_listeners=True)
        streams = self.bridge.streams
        streams.watch(self.truth_pub, self.fiducial_pub)
        self.listened = streams.listened
        self.check_listeners = streams.check_listeners


class MockBridge(Node):
    def __init__(self):
        super().__init__('mock_bridge')
        robots, single = declare_robots(
            self, 'robot names hosted by this process; empty = one robot, this namespace')
        start = declare_initial_poses(self, robots,
                                      'x [m], y [m], theta [rad] per robot in the map frame')
        links = list(self.declare_parameter(
            'serial_links', Parameter.Type.STRING_ARRAY,
            _descriptor('per robot: the pty symlink of its simulated MCU (firmware C), '
                        '\'\' = driven in-process; empty = every robot in-process')).value or [])
        spec = self.declare_parameter('serial_faults', '', _descriptor(
            'fault spec of the serial links, e.g. corrupt=0.01,drop=0.01')).value
        profile = self.declare_parameter('noise_profile', 'realistic',
                                         _descriptor('plant noise profile (ideal, realistic)')).value
        seed = self.declare_parameter('seed', 0, _descriptor('simulator random seed')).value
        rate = self.declare_parameter('publish_rate_hz', 50.0,
                                      _descriptor('plant step rate [Hz]')).value
        odom_rate = self.declare_parameter(
            'odom_rate_hz', 0.0, _descriptor('odom/wheel_states/imu rate of the in-process robots '
                                             '[Hz], at most publish_rate_hz; 0 = publish_rate_hz')).value
        cmd_timeout_s = self.declare_parameter(
            'cmd_timeout_s', 0.5, _descriptor('stop the wheels when cmd_vel is older [s]')).value
        scales = self.declare_parameter(
            'speed_scales', Parameter.Type.DOUBLE_ARRAY,
            _descriptor('per-robot factor on the motors\' actual speed (live)')).value or []
        odom_errors = list(self.declare_parameter(
            'initial_odom_errors', Parameter.Type.DOUBLE_ARRAY,
            _descriptor('x [m], y [m], theta [rad] per robot: odometry start minus true start '
                        '(map frame); empty = none')).value or [])
        self.state_file = self.declare_parameter(
            'state_file', '', _descriptor('the world state file (true poses, wheel angles, odometry; '
                                          'read at start when it exists, written every STATE_PERIOD_S)')).value
        if links and len(links) != len(robots):
            raise ValueError(f'serial_links: need one per robot ({len(robots)}; \'\' for a robot '
                             f'driven in-process), got {len(links)}')
        links = links or [''] * len(robots)
        if any(links) and self.state_file:
            raise ValueError('state_file: not with serial_links (those robots\' odometry is their '
                             'bridge\'s)')
        faults = LinkFaults.parse(spec)
        saved = read_state(self.state_file, robots, {'truth': 3, 'wheel_angles': 3, 'odom': 3}) \
            if self.state_file else None
        self._state_saved: dict | None = None     # what the state file holds (None: not written)
        self._state_time = -math.inf              # when it was written [s, monotonic]
        self.seed = seed
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f'publish_rate_hz: must be a finite number > 0, got {rate}')
        if not (math.isfinite(odom_rate) and 0 <= odom_rate <= rate):
            raise ValueError(f'odom_rate_hz: must be 0 (= publish_rate_hz) or in (0, {rate:g}] Hz '
                             f'(publish_rate_hz), got {odom_rate}')
        # The in-process robots' readings, on the plant's time: every step, or every few.
        self._odom_rate = RateDivider(odom_rate) if 0 < odom_rate < rate else None
        self._since_sample_s = 0.0
        if odom_errors and len(odom_errors) != 3 * len(robots):
            raise ValueError(f'initial_odom_errors: need 3 numbers (x, y, theta) per robot, '
                             f'{3 * len(robots)} for {len(robots)} robots; got {len(odom_errors)}')
        odom_start = [Pose2D(p.x + odom_errors[3 * i], p.y + odom_errors[3 * i + 1],
                             p.theta + odom_errors[3 * i + 2]) if odom_errors else p
                      for i, p in enumerate(start)]
        if saved is not None:
            start = [Pose2D(*saved[n]['truth']) for n in robots]
            odom_start = [Pose2D(*saved[n]['odom']) for n in robots]
        self.world = SimWorld(start, profile, seed=seed, grid=declare_map(self))
        self.plant = self.world.plant
        if saved is not None:
            for i, n in enumerate(robots):
                self.plant.wheel_angle[i] = saved[n]['wheel_angles']
        self.collisions = CollisionReporter(self, robots)
        self.robots: list[_Robot] = []
        prefixes = []
        for i, name in enumerate(robots):
            prefix = '' if single else f'{name}/'
            frame = frame_prefix(self.get_namespace()) if single else f'{name}/'
            robot = _Robot(self, name, prefix, frame, links[i])
            if not links[i]:
                prefixes.append((frame, prefix))
                robot.drive(self, SimDriver(self.world, i, odom_start[i], cmd_timeout_s), prefix)
            self.robots.append(robot)
        self.driven = [r for r in self.robots if r.driver is not None]    # in-process robots
        self.frames = RobotFrames(self, prefixes, DEFAULT_ROBOT) if prefixes else None
        # The serial robots' boards: the firmware's C behind a pty each, all in one thread that
        # steps the world (then this node's timer only publishes it).
        self.boards = [SimulatedMcu(world=self.world, index=i, faults=faults, seed=seed + i,
                                    link_path=r.link, record_events=False)
                       for i, r in enumerate(self.robots) if r.link]
        self.board_loop = BoardLoop(self.world, self.boards) if self.boards else None
        self.steps = 0
        self.diagnostics = Diagnostics(self, self._statuses)
        self.add_on_set_parameters_callback(self._on_parameters)
        self._apply_speed_scales(scales)
        # The world runs in real time (omnifleet_core.sim.driver.RealTimeStepper), stepped by this
        # node's timer, or by the boards' thread when there are boards.
        self.stepper = RealTimeStepper(self.world, [r.driver for r in self.driven],
                                       stepped_elsewhere=self.board_loop is not None)
        # Stamps: the ROS time of the real moment a plant instant is simulated at (the world's clock,
        # which falls behind real time only across a stall, for the whole world alike).
        self._ros_minus_monotonic_ns = self.get_clock().now().nanoseconds - time.monotonic_ns()
        self._last_latch_publish = -math.inf
        self._last_listener_check = time.monotonic()
        self.create_timer(1.0 / rate, self._tick)
        if self.board_loop is not None:
            self.board_loop.start()
        self.get_logger().info(
            f'simulating {len(robots)} robot(s) {robots} with noise profile {profile!r}, seed {seed}'
            + ''.join(f'; {r.name} through its simulated MCU on {r.link}' for r in self.robots if r.link)
            + (f' (faults {spec})' if spec and self.boards else ''))
        if saved is not None:
            self.get_logger().warning(
                f'resumed the world of {self.state_file}: '
                + ', '.join(f'{n} at ({p.x:.3f}, {p.y:.3f}, {p.theta:.3f})' for n, p in zip(robots, start)))

    def _apply_speed_scales(self, scales) -> None:
        scales = list(scales)
        if scales and len(scales) != len(self.robots):
            raise ValueError(f'speed_scales: need one per robot ({len(self.robots)}), got {len(scales)}')
        if any(not (s >= 0 and math.isfinite(s)) for s in scales):
            raise ValueError('speed_scales: each must be a finite number >= 0')
        with self.world.lock:
            self.plant.speed_scale[:] = scales if scales else 1.0

    def _on_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'speed_scales':
                try:
                    self._apply_speed_scales(p.value or [])
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # Docking latch -------------------------------------------------------------------------------
    def _latch_news(self, stamp) -> None:
        """After the world stepped: the latches' events logged, the dock sensors' readings and the
        latch_state diagnostics published."""
        for news in self.world.take_latch_news():
            robot, peer, e = self.robots[news.robot], self.robots[news.peer], news.record
            if news.event is LatchEvent.ENGAGED:
                self.get_logger().info(
                    f'{robot.name}: latched to {peer.name} (true errors: misalignment '
                    f'{e.errors.misalignment_m * 1000:+.2f} mm, gap '
                    f'{e.errors.gap_m * 1000:+.2f} mm, heading '
                    f'{math.degrees(e.errors.heading_rad):+.3f} deg, closing '
                    f'{e.closing_speed_mps:.3f} m/s)')
            else:
                self.get_logger().warning(f'{robot.name}: bumped {peer.name} without '
                                          f'latching: {e.reason}')
        for r in self.world.take_readings():
            msg = PoseStamped()
            msg.header.stamp = self._stamp(r.reading.t_s)
            msg.header.frame_id = f'{self.robots[r.beacon].frame}base_link'
            msg.pose.position.x = float(r.reading.pose.x)
            msg.pose.position.y = float(r.reading.pose.y)
            msg.pose.orientation = yaw_to_quaternion(r.reading.pose.theta)
            self.robots[r.robot].sensor_pub.publish(msg)
        everyone = time.monotonic() - self._last_latch_publish >= 1.0
        if everyone:
            self._last_latch_publish = time.monotonic()
        for i, robot in enumerate(self.robots):
            slot = self.world.latches[i]
            now = (slot.armed, slot.engaged)
            # Every step while docking; else on change and at 1 Hz.
            if (slot.armed and not slot.engaged) or now != robot.reported_latch or everyone:
                robot.reported_latch = now
                self._publish_latch(i)

    def _publish_latch(self, i: int) -> None:
        robot = self.robots[i]
        slot = self.world.latches[i]
        state = LatchState()
        state.peer = self.robots[slot.peer].name if slot.peer >= 0 else ''
        state.mode = slot.mode
        state.armed = slot.armed
        state.engaged = slot.engaged
        state.bumps = slot.bumps
        state.last_bump_reason = slot.last_bump_reason
        state.fight_rad_s = float(self.plant.fight_rad_s(i))
        robot.latch_pub.publish(state)

    def _stamp(self, t_plant_s: float):
        """The ROS stamp of plant time ``t_plant_s`` on the world's clock (plant time plus its offset
        to time.monotonic()): intervals between stamps are the intervals the sensors measured, and a
        robot's bridge on its MCU's serial link, which maps the MCU's clock (the same world clock) to
        the host's, stamps the same instant alike."""
        return Time(nanoseconds=self._ros_minus_monotonic_ns
                    + int(round((self.world.clock_offset_s + t_plant_s) * 1e9))).to_msg()

    def _tick(self) -> None:
        with self.world.lock:
            self._tick_locked()

    def _tick_locked(self) -> None:
        now = time.monotonic()
        dt = self.stepper.advance(now)
        stamp = self._stamp(self.world.time_s)
        self._latch_news(stamp)
        for collision in self.world.take_collisions():
            self.collisions.report(collision, self._stamp(collision.t_s))
        if now - self._last_listener_check >= LISTENER_CHECK_S:
            self._last_listener_check = now
            for robot in self.robots:
                robot.check_listeners()
        self.steps += 1
        self._since_sample_s += dt
        sample = self._odom_rate is None or self._odom_rate.due(self.world.time_s)
        poses, angles = [], []
        for i, robot in enumerate(self.robots):
            if robot.listened(robot.truth_pub):
                truth = self.plant.true_pose(i)
                robot.truth_pub.publish(robot.truth_writer.serialize(
                    stamp.sec, stamp.nanosec, float(truth.x), float(truth.y), float(truth.theta),
                    0.0, 0.0, 0.0, 0.0, 0.0))
            self._publish_fiducials(i, robot)
            if robot.driver is None or not sample:
                continue
            update = robot.driver.sample(self._since_sample_s)
            robot.bridge.publish(update, stamp)
            poses.append(update.pose)
            angles.append(update.wheel_angles_rad)
        if sample:
            self._since_sample_s = 0.0
            if self.frames is not None:
                self.frames.publish(stamp.sec, stamp.nanosec, poses, angles)
        if self.state_file and now - self._state_time >= STATE_PERIOD_S:
            self._state_time = now
            self._save_state()

    def _save_state(self) -> None:
        """Write the world to the state file, unless it holds this world already."""
        robots = {}
        for i, robot in enumerate(self.robots):
            truth, odom = self.plant.true_pose(i), robot.driver.odometry.pose
            robots[robot.name] = {
                'truth': [float(truth.x), float(truth.y), float(truth.theta)],
                'wheel_angles': [float(a) for a in self.plant.wheel_angle[i]],
                'odom': [float(odom.x), float(odom.y), float(odom.theta)]}
        if robots != self._state_saved:
            write_state(self.state_file, {'robots': robots})
            self._state_saved = robots

    def _statuses(self):
        """The world's (OK while stepping), then each in-process robot's bridge's."""
        with self.world.lock:
            world = status(self, 'mock_bridge', 'world', OK,
                           f'simulating {len(self.robots)} robot(s)', '',
                           {'steps': self.steps, 'robots': len(self.robots),
                            'through_serial': ','.join(r.name for r in self.robots if r.link)})
            return [world] + [r.bridge.status() for r in self.driven]

    def _publish_fiducials(self, index: int, robot: _Robot) -> None:
        """The camera measurements of this tick, stamped on the ROS clock (taken in any case, so
        that the queue is drained; the gyro is its driver's, or its board's)."""
        for m in self.world.sensors.take(index):
            if isinstance(m, FiducialSighting) and robot.listened(robot.fiducial_pub):
                msg = FiducialSightingMsg(stamp=self._stamp(m.t_s), col=m.col, row=m.row,
                                          x_m=m.x_m, y_m=m.y_m, theta_rad=m.theta_rad)
                robot.fiducial_pub.publish(msg)

    def shutdown_hook(self) -> None:
        if self.board_loop is not None:
            self.board_loop.stop()
        with self.world.lock:
            for i in range(len(self.robots)):
                self.world.stop(i)


def main(argv=None) -> int:
    return run_node(MockBridge, argv, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
