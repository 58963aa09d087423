"""bridge: one robot's ROS side over a ``RobotDriver`` (omnifleet_core/driver.py), simulated or real.

Parameter ``driver`` chooses the robot's electronics: ``serial`` (default: the STM32 motor controller
on ``port``, docs/protocol.md; omnifleet_core.protocol.serial_driver) or ``sim`` (a simulated robot of
its own, a one-robot world of omnifleet_core.sim: omnifleet_core.sim.driver). ``mock_bridge`` hosts the
same per-robot bridge (:class:`RobotBridge`) for every robot of its world it drives in-process, so every
message below is built here, once, whatever drives the robot. Topics (relative to the robot's
namespace):

  cmd_vel       in   geometry_msgs/Twist          body-frame twist [m/s, rad/s]; inverse kinematics to
                                                  wheel speeds [rad/s], which the driver saturates by
                                                  one common factor;
                                                  the driver commands zero when it is older than
                                                  cmd_timeout_s; a non-finite one is dropped (wheels
                                                  stopped, counted, WARN in the diagnostics)
  odom          out  nav_msgs/Odometry            wheel odometry from the encoder counts (frame
                                                  <ns>/odom, child <ns>/base_link), encoder-only
                                                  covariance (omnifleet_core.odometry)
  wheel_states  out  sensor_msgs/JointState       wheel1..3 angle [rad] and speed [rad/s]
  imu           out  sensor_msgs/Imu              gyro yaw rate [rad/s]: the mean since the last message
                                                  (no orientation, no acceleration); its variance the
                                                  driver's (the simulator's noise profile, or the board's
                                                  nominal gyro)
All three are stamped with the time the readings were taken (a serial MCU's clock mapped to the
host's; the simulated world's clock).
  set_odometry  in   geometry_msgs/PoseWithCovarianceStamped  a re-seed of the odometry: it goes on
                                                  from this pose (frame <ns>/odom; the counts baseline
                                                  kept, the covariance not used), e.g. the dock
                                                  coordinator's at an undock (docs/docking.md, Undock); one
                                                  that is not finite, not in this robot's odom frame,
                                                  not a rotation about z, or more than 1 m from the
                                                  odometry (omnifleet_core.odometry) is refused with
                                                  a logged reason and counted (WARN in the diagnostics)
  latch         srv  std_srvs/SetBool             docking latch: true = engage (arm), false = release;
                                                  fails while the driver cannot command the robot
  latch_engaged out  std_msgs/Bool                the latch switch (never the actuator's state), on
                                                  change and at 1 Hz; not advertised when latch_sensor
                                                  is false
  robot_description out std_msgs/String (latched) the robot's URDF (omnifleet_core.description)
  /tf, /tf_static out tf2_msgs/TFMessage          <ns>/odom -> <ns>/base_link and the wheel joints
                                                  (stamped like odom); the sensor and latch links
  /diagnostics  out  diagnostic_msgs/DiagnosticArray  '<robot>/bridge: link': the link state (OK; WARN
                                                  while handshaking or after a dropped cmd_vel; ERROR
                                                  stale or disconnected) and the driver's counters,
                                                  1 Hz and on a link change

Serial link behaviour (omnifleet_core.protocol.host_link): bad frames are dropped and counted, never
acted on; no valid STATE frame for stale_after_s -> link STALE, zero commands with brake, odometry held;
a vanished port is reopened every 0.5 s; an MCU reboot re-baselines the counts.

Parameters: driver (serial | sim), initial_pose (x, y, theta: the odom frame start; with sim also the
robot's true pose), wheel_radius_m, wheel_base_m (the nominal robot's, omnifleet_core.robot),
cmd_timeout_s, odom_rate_hz, latch_sensor (false when no latch switch is wired: nothing is published
on latch_engaged, so that a dock coordinator sees the sensor is missing instead of a switch that never
closes). Serial: port (use the /dev/serial/by-id/ path), baud, stale_after_s, and what the HELLO sends
the MCU: pid_kp, pid_ki, pid_kd, mcu_command_timeout_ms. Sim: noise_profile, seed.
"""
from __future__ import annotations

import math
import threading
import time

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from omnifleet_core.driver import DriverUpdate, LinkState, RobotDriver
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.odometry import check_odometry_seed
from omnifleet_core.robot import RobotParams
from omnifleet_ros import qos
from omnifleet_ros.cdr import twist_from_cdr
from omnifleet_ros.conversions import frame_prefix, quaternion_to_yaw
from omnifleet_ros.diagnostics import ERROR, OK, WARN, Diagnostics, status
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.robot_streams import RobotStreams
from omnifleet_ros.tf_publishing import RobotFrames

_LEVEL = {LinkState.OK: OK, LinkState.HANDSHAKE: WARN, LinkState.STALE: ERROR,
          LinkState.DISCONNECTED: ERROR}
_MESSAGE = {LinkState.OK: 'link OK', LinkState.HANDSHAKE: 'waiting for HELLO_ACK',
            LinkState.STALE: 'link stale: no valid state frame, motors commanded zero',
            LinkState.DISCONNECTED: 'serial port not open'}
_ZERO = (0.0, 0.0, 0.0)


def _describe(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text)


class RobotBridge:
    """The ROS side of one robot on ``node`` over ``driver`` (module docstring): its cmd_vel, latch
    service, latch_engaged, odom, wheel_states and imu under ``prefix`` (topic prefix, '' or
    'robot1/'), frames prefixed ``frame``. The host node calls :meth:`publish` with each driver
    update and a stamp, publishes the TF of what was published (one TFMessage for all its robots),
    and collects :meth:`status` for its diagnostics. ``min_period_s``: updates closer than this to
    the last published one are folded into the next (their gyro readings included)."""

    def __init__(self, node: Node, driver: RobotDriver, robot: str, prefix: str, frame: str,
                 params: RobotParams, latch_sensor: bool = True, track_listeners: bool = False,
                 min_period_s: float = 0.0):
        self.node = node
        self.driver = driver
        self.robot = robot
        self.params = params
        self.min_period_s = min_period_s
        self.streams = RobotStreams(node, prefix, frame, track_listeners=track_listeners)
        self.latch_pub = (qos.publisher(node, Bool, f'{prefix}latch_engaged', 'latch_engaged')
                          if latch_sensor else None)
        qos.subscription(node, Twist, f'{prefix}cmd_vel', 'cmd_vel', 'bridge',
                         lambda data: self.on_cmd_vel(twist_from_cdr(data)), raw=True)
        node.create_service(SetBool, f'{prefix}latch', self._on_latch)
        self.odom_frame = f'{frame}odom'
        qos.subscription(node, PoseWithCovarianceStamped, f'{prefix}set_odometry', 'set_odometry',
                         'bridge', self.on_set_odometry)
        self.pose: Pose2D | None = None           # the odometry as last published
        self.bad_cmd_vel = 0
        self._bad_reported = 0
        self.bad_seeds = 0
        self._bad_seeds_reported = 0
        self.engaged: bool | None = None          # the latch switch, as last published
        self._gyro_angle = 0.0                    # rad, integrated since the last imu message
        self._gyro_period = 0.0                   # s
        self._last_publish_s = -math.inf

    # Inputs --------------------------------------------------------------------------------------
    def on_cmd_vel(self, v: tuple[float, float, float]) -> None:
        """A body twist (linear.x, linear.y, angular.z of a cmd_vel)."""
        if not all(math.isfinite(c) for c in v):
            self.bad_cmd_vel += 1
            self.driver.set_wheel_speeds(_ZERO)
            self.node.get_logger().warning(f'{self.robot}: dropped a non-finite cmd_vel {v} '
                                           f'({self.bad_cmd_vel} so far); wheels stopped',
                                           throttle_duration_sec=1.0)
            return
        self.driver.set_wheel_speeds(inverse_kinematics(*v, self.params))   # saturated by the driver

    def on_set_odometry(self, msg: PoseWithCovarianceStamped) -> None:
        """A re-seed of the odometry (module docstring), taken or refused with a logged reason."""
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        reason = check_odometry_seed((p.x, p.y), (q.x, q.y, q.z, q.w), msg.header.frame_id,
                                     self.odom_frame, self.pose)
        log = self.node.get_logger()
        if reason is not None:
            self.bad_seeds += 1
            log.warning(f'{self.robot}: refused a re-seed of its odometry ({self.bad_seeds} so far): '
                        f'{reason}')
            return
        seed = Pose2D(p.x, p.y, quaternion_to_yaw(q))
        before = self.driver.reseed_odometry(seed)
        log.info(f'{self.robot}: odometry re-seeded at ({seed.x:.4f}, {seed.y:.4f}, '
                 f'{seed.theta:.4f}) from ({before.x:.4f}, {before.y:.4f}, {before.theta:.4f}): '
                 f'moved {before.distance_to(seed) * 1000:.1f} mm, '
                 f'{math.degrees(math.remainder(seed.theta - before.theta, math.tau)):+.2f} deg')

    def _on_latch(self, request, response):
        engage = bool(request.data)
        response.success = self.driver.set_latch(engage)
        if not response.success:
            response.message = (f'{self.robot}: link {self.driver.link_state.value}: the robot cannot '
                                f'be commanded now')
            return response
        sensed = ('no latch sensor' if self.latch_pub is None else
                  f'sensed {"engaged" if self.engaged else "not engaged"} so far (see latch_engaged)')
        response.message = f'{self.robot}: latch {"engage" if engage else "release"} commanded; {sensed}'
        self.node.get_logger().info(response.message)
        return response

    # Outputs -------------------------------------------------------------------------------------
    def publish(self, u: DriverUpdate, stamp) -> bool:
        """The latch switch on change; odom, wheel_states and imu of ``u`` stamped ``stamp`` unless
        within ``min_period_s`` of the last (then False: nothing for TF either)."""
        if self.latch_pub is not None and u.latch_engaged is not None and u.latch_engaged != self.engaged:
            self.engaged = u.latch_engaged
            self.latch_pub.publish(Bool(data=u.latch_engaged))
        if u.gyro_period_s > 0:
            self._gyro_angle += u.gyro_z_rad_s * u.gyro_period_s
            self._gyro_period += u.gyro_period_s
        if self.min_period_s > 0:
            now = time.monotonic()
            if now - self._last_publish_s < self.min_period_s * 0.9:
                return False
            self._last_publish_s = now
        streams = self.streams
        self.pose = u.pose
        streams.odometry(stamp, u.pose, u.twist, u.distance_m)
        streams.wheels(stamp, u.wheel_angles_rad, u.wheel_speeds_rad_s)
        if self._gyro_period > 0:
            if streams.listened(streams.imu_pub):
                streams.gyro(stamp, self._gyro_angle / self._gyro_period,
                             self.driver.gyro_variance(self._gyro_period))
            self._gyro_angle = self._gyro_period = 0.0
        return True

    def status(self):
        """This robot's diagnostics status (and the latch switch again: its 1 Hz repeat)."""
        if self.latch_pub is not None and self.engaged is not None:
            self.latch_pub.publish(Bool(data=self.engaged))
        state = self.driver.link_state
        level, message = _LEVEL[state], f'{_MESSAGE[state]} ({self.driver.describe()})'
        dropped, self._bad_reported = self.bad_cmd_vel - self._bad_reported, self.bad_cmd_vel
        refused, self._bad_seeds_reported = self.bad_seeds - self._bad_seeds_reported, self.bad_seeds
        if dropped and level == OK:
            level, message = WARN, f'dropped {dropped} non-finite cmd_vel ({self.driver.describe()})'
        elif refused and level == OK:
            level, message = WARN, (f'refused {refused} re-seed(s) of the odometry '
                                    f'({self.driver.describe()})')
        return status(self.node, 'bridge', 'link', level, message, self.robot,
                      {'driver': self.driver.kind, 'bad_cmd_vel': self.bad_cmd_vel,
                       'bad_seeds': self.bad_seeds, **self.driver.diagnostic_values()})


class Bridge(Node):
    """The ``bridge`` node: one robot, its driver chosen by parameter (module docstring)."""

    def __init__(self):
        super().__init__('bridge')
        kind = self.declare_parameter('driver', 'serial', _describe(
            'the robot\'s electronics: serial (the STM32 on port) or sim (a simulated robot)')).value
        pose = list(self.declare_parameter('initial_pose', [0.0, 0.0, 0.0],
                                           _describe('x [m], y [m], theta [rad]: odom frame start')).value)
        radius = self.declare_parameter('wheel_radius_m', RobotParams.wheel_radius_m,
                                        _describe('omni wheel radius [m]')).value
        base = self.declare_parameter('wheel_base_m', RobotParams.wheel_base_m,
                                      _describe('centre-to-wheel distance L [m]')).value
        cmd_timeout_s = self.declare_parameter(
            'cmd_timeout_s', 0.5, _describe('command zero when cmd_vel is older [s]')).value
        rate = self.declare_parameter('odom_rate_hz', 50.0,
                                      _describe('odom/wheel_states/imu publish rate limit [Hz]')).value
        latch_sensor = self.declare_parameter(
            'latch_sensor', True, _describe('a latch switch is wired (false: none; latch_engaged is '
                                            'then not published)')).value
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f'initial_pose: need 3 finite numbers (x, y, theta), got {pose}')
        if not rate > 0:
            raise ValueError(f'odom_rate_hz: must be > 0, got {rate}')
        if not cmd_timeout_s > 0:
            raise ValueError(f'cmd_timeout_s: must be > 0, got {cmd_timeout_s}')
        self.params = RobotParams(wheel_radius_m=radius, wheel_base_m=base)
        start = Pose2D(*pose)
        self._state_changed = threading.Event()
        self._stepper = None
        if kind == 'serial':
            driver = self._serial_driver(start, cmd_timeout_s, latch_sensor)
        elif kind == 'sim':
            driver = self._sim_driver(start, cmd_timeout_s, rate)
        else:
            raise ValueError(f'driver: serial or sim, got {kind!r}')
        self.driver = driver
        frame = frame_prefix(self.get_namespace())
        self.robot = RobotBridge(self, driver, self.get_namespace().strip('/') or 'robot', '', frame,
                                 self.params, latch_sensor=latch_sensor,
                                 min_period_s=0.0 if kind == 'sim' else 1.0 / rate)
        self.frames = RobotFrames(self, [(frame, '')], self.params)
        self.diagnostics = Diagnostics(self, lambda: [self.robot.status()])
        self.create_timer(0.02, self._diagnostics_on_change)
        driver.start(self._on_update)
        self.get_logger().info(f'bridge of {self.robot.robot}: {driver.describe()}')

    def _serial_driver(self, start: Pose2D, cmd_timeout_s: float, latch_sensor: bool):
        from omnifleet_core.protocol.host_link import HostLinkConfig
        from omnifleet_core.protocol.serial_driver import SerialDriver
        port = self.declare_parameter('port', '/dev/serial0',
                                      _describe('serial device; prefer /dev/serial/by-id/...')).value
        baud = self.declare_parameter('baud', 115200, _describe('UART baud rate')).value
        stale = self.declare_parameter('stale_after_s', 0.1,
                                       _describe('link stale without a valid STATE frame [s]')).value
        defaults = HostLinkConfig()
        gains = {name: self.declare_parameter(name, getattr(defaults, key), _describe(text)).value
                 for name, key, text in (
                     ('pid_kp', 'kp', 'wheel PID on the MCU: duty per count/s of error'),
                     ('pid_ki', 'ki', 'wheel PID: duty per count of integrated error'),
                     ('pid_kd', 'kd', 'wheel PID: duty per count/s^2'))}
        timeout_ms = self.declare_parameter('mcu_command_timeout_ms', defaults.command_timeout_ms,
                                            _describe('the MCU brakes without a command this long [ms]')).value
        for name, value in gains.items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name}: must be a finite number >= 0, got {value}')
        config = HostLinkConfig(params=self.params, stale_after_s=stale, kp=gains['pid_kp'],
                                ki=gains['pid_ki'], kd=gains['pid_kd'], command_timeout_ms=timeout_ms,
                                targets_hold_s=cmd_timeout_s)
        return SerialDriver(port, config, start, baud=baud, latch_sensor=latch_sensor,
                            on_state=self._on_state)

    def _sim_driver(self, start: Pose2D, cmd_timeout_s: float, rate: float):
        from omnifleet_core.sim.driver import RealTimeStepper, SimDriver
        from omnifleet_core.sim.world import SimWorld
        profile = self.declare_parameter('noise_profile', 'realistic',
                                         _describe('plant noise profile (ideal, realistic)')).value
        seed = self.declare_parameter('seed', 0, _describe('simulator random seed')).value
        world = SimWorld([start], profile, seed=seed, params=self.params)
        driver = SimDriver(world, 0, start, cmd_timeout_s)
        self._stepper = RealTimeStepper(world, [driver])
        self.create_timer(1.0 / rate, self._step)
        return driver

    def _step(self) -> None:
        """driver sim: the world to now, then its sample (delivered to _on_update)."""
        world = self._stepper.world
        with world.lock:
            self.driver.sample(self._stepper.advance(time.monotonic()))

    # Updates (serial: on the link thread) --------------------------------------------------------
    def _on_update(self, u: DriverUpdate) -> None:
        try:
            # Stamped when the readings were taken (the host's clock), not when they arrived.
            stamp = (self.get_clock().now()
                     - Duration(nanoseconds=int(max(0.0, time.monotonic() - u.host_time_s) * 1e9))).to_msg()
            if self.robot.publish(u, stamp):
                self.frames.publish(stamp.sec, stamp.nanosec, [u.pose], [u.wheel_angles_rad])
        except Exception as exc:  # the link thread must survive a publish failing at shutdown
            if rclpy.ok(context=self.context):
                self.get_logger().error(f'publishing odometry failed: {exc}', throttle_duration_sec=1.0)

    def _on_state(self, before: LinkState, after: LinkState) -> None:
        text = f'link {before.value} -> {after.value} ({self.driver.describe()})'
        if after in (LinkState.OK, LinkState.HANDSHAKE):
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)
        self._state_changed.set()

    def _diagnostics_on_change(self) -> None:
        if self._state_changed.is_set():
            self._state_changed.clear()
            self.diagnostics.publish()

    def shutdown_hook(self) -> None:
        """Stop the wheels, then the driver (a serial MCU's watchdog would brake anyway)."""
        self.driver.stop()


def main(argv=None) -> int:
    return run_node(Bridge, argv)


if __name__ == '__main__':
    raise SystemExit(main())
