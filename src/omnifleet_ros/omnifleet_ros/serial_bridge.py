"""serial_bridge: one robot's STM32 motor controller over a serial port (docs/protocol.md).

The same topic contract as mock_bridge, so everything above it is unchanged (relative to the robot's
namespace):
  cmd_vel       in   geometry_msgs/Twist          body-frame twist [m/s, rad/s]; zero after cmd_timeout_s
  odom          out  nav_msgs/Odometry            wheel odometry from the MCU's cumulative encoder counts
                                                  (frame <ns>/odom, child <ns>/base_link)
  wheel_states  out  sensor_msgs/JointState       wheel1..3 angle [rad] and speed [rad/s]
  imu           out  sensor_msgs/Imu              gyro yaw rate [rad/s]: the mean since the last message
                                                  (no orientation, no acceleration)
All three are stamped with the time the MCU took the readings (its clock mapped to the host's).
  robot_description out std_msgs/String (latched)     the robot's URDF (omnifleet_core.description)
  /diagnostics  out  diagnostic_msgs/DiagnosticArray   link state and statistics, 1 Hz and on change
  /tf, /tf_static out tf2_msgs/TFMessage          <ns>/odom -> <ns>/base_link and the wheel joints
                                                  (stamped like odom); the sensor and latch links
  latch         srv  std_srvs/SetBool             docking latch: true = engage, false = release
  latch_engaged out  std_msgs/Bool                the latch switch as the MCU reads it (STATE latch bit
                                                  ENGAGED, never the actuator's state), on change and at
                                                  1 Hz; not advertised when latch_sensor is false

Link behaviour (omnifleet_core.protocol.host_link): bad frames are dropped and counted, never acted on;
no valid STATE frame for stale_after_s -> link STALE (diagnostics ERROR), zero commands with brake,
odometry held; a vanished port is reopened every 0.5 s; an MCU reboot re-baselines the counts.

Parameters: port (use the /dev/serial/by-id/ path), baud, initial_pose (x, y, theta in the odom
frame), wheel_radius_m, wheel_base_m, cmd_timeout_s, stale_after_s, odom_rate_hz, latch_sensor (false
when the robot has no latch switch wired: then nothing is published on latch_engaged, so that a dock
coordinator sees the sensor is missing instead of a switch that never closes), and what the HELLO
sends the MCU: pid_kp, pid_ki, pid_kd, mcu_command_timeout_ms.
"""
from __future__ import annotations

import math
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Twist
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.protocol import LatchCommand, LatchState
from omnifleet_core.protocol.host_link import HostLink, HostLinkConfig, LinkState, OdometryUpdate
from omnifleet_core.protocol.serial_link import LinkDriver, SerialTransport
from omnifleet_core.robot import RobotParams
from omnifleet_ros.conversions import frame_prefix
from omnifleet_ros.diagnostics import Diagnostics, status
from omnifleet_ros import qos
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.robot_streams import RobotStreams
from omnifleet_ros.tf_publishing import RobotFrames

GYRO_VARIANCE = 1e-4     # of the reported mean yaw rate [rad^2/s^2] (the MCU's gyro, nominal)
_LEVEL = {LinkState.OK: DiagnosticStatus.OK, LinkState.HANDSHAKE: DiagnosticStatus.WARN,
          LinkState.STALE: DiagnosticStatus.ERROR, LinkState.DISCONNECTED: DiagnosticStatus.ERROR}


def _describe(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text)


class SerialBridge(Node):
    def __init__(self):
        super().__init__('serial_bridge')
        port = self.declare_parameter('port', '/dev/serial0',
                                      _describe('serial device; prefer /dev/serial/by-id/...')).value
        baud = self.declare_parameter('baud', 115200, _describe('UART baud rate')).value
        pose = list(self.declare_parameter('initial_pose', [0.0, 0.0, 0.0],
                                           _describe('x [m], y [m], theta [rad]: odom frame start')).value)
        radius = self.declare_parameter('wheel_radius_m', RobotParams.wheel_radius_m,
                                        _describe('omni wheel radius [m]')).value
        base = self.declare_parameter('wheel_base_m', RobotParams.wheel_base_m,
                                      _describe('centre-to-wheel distance L [m]')).value
        self.cmd_timeout_s = self.declare_parameter(
            'cmd_timeout_s', 0.5, _describe('command zero when cmd_vel is older [s]')).value
        stale = self.declare_parameter('stale_after_s', 0.1,
                                       _describe('link stale without a valid STATE frame [s]')).value
        rate = self.declare_parameter('odom_rate_hz', 50.0,
                                      _describe('odom/wheel_states/imu publish rate limit [Hz]')).value
        defaults = HostLinkConfig()
        kp = self.declare_parameter('pid_kp', defaults.kp,
                                    _describe('wheel PID on the MCU: duty per count/s of error')).value
        ki = self.declare_parameter('pid_ki', defaults.ki,
                                    _describe('wheel PID: duty per count of integrated error')).value
        kd = self.declare_parameter('pid_kd', defaults.kd, _describe('wheel PID: duty per count/s^2')).value
        timeout_ms = self.declare_parameter('mcu_command_timeout_ms', defaults.command_timeout_ms,
                                            _describe('the MCU brakes without a command this long [ms]')).value
        has_latch_sensor = self.declare_parameter(
            'latch_sensor', True, _describe('a latch switch is wired to the MCU (false: none; '
                                            'latch_engaged is then not published)')).value
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f'initial_pose: need 3 finite numbers (x, y, theta), got {pose}')
        if not rate > 0:
            raise ValueError(f'odom_rate_hz: must be > 0, got {rate}')
        self.params = RobotParams(wheel_radius_m=radius, wheel_base_m=base)
        self.frame = frame_prefix(self.get_namespace())
        self.streams = RobotStreams(self, '', self.frame)     # odom, wheel_states, imu
        self.frames = RobotFrames(self, [(self.frame, '')], self.params)
        self.latch_pub = (qos.publisher(self, Bool, 'latch_engaged', 'latch_engaged')
                          if has_latch_sensor else None)
        qos.subscription(self, Twist, 'cmd_vel', 'cmd_vel', 'bridge', self._on_cmd_vel)
        self.create_service(SetBool, 'latch', self._on_latch)
        self._latch_engaged: bool | None = None
        self._gyro_angle = 0.0      # rad, integrated since the last imu message
        self._gyro_period = 0.0     # s
        self.bad_cmd_vel = 0
        self._last_cmd_s = -math.inf
        self._zeroed = True
        self._publish_period_s = 1.0 / rate
        self._last_publish_s = -math.inf
        self._state_changed = threading.Event()
        for name, value in (('pid_kp', kp), ('pid_ki', ki), ('pid_kd', kd)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name}: must be a finite number >= 0, got {value}')
        config = HostLinkConfig(params=self.params, stale_after_s=stale, kp=kp, ki=ki, kd=kd,
                                command_timeout_ms=timeout_ms)
        link = HostLink(config, Pose2D(*pose))
        self.driver = LinkDriver(SerialTransport(port, baud), link, on_update=self._on_update,
                                 on_state=self._on_state)
        self.port = port
        self.create_timer(0.1, self._watch_cmd_vel)
        self.diagnostics = Diagnostics(self, self._statuses)
        self.create_timer(0.02, self._diagnostics_on_change)
        self.driver.start()
        self.get_logger().info(f'serial bridge on {port} at {baud} baud')

    # cmd_vel -> wheel targets ---------------------------------------------------------------------
    def _on_cmd_vel(self, msg: Twist) -> None:
        v = (msg.linear.x, msg.linear.y, msg.angular.z)
        if not all(math.isfinite(c) for c in v):
            self.bad_cmd_vel += 1
            self.driver.set_wheel_speeds((0.0, 0.0, 0.0))
            self.get_logger().warning(f'dropped a non-finite cmd_vel {v} ({self.bad_cmd_vel} so far); '
                                      f'wheels stopped', throttle_duration_sec=1.0)
            return
        self.driver.set_wheel_speeds(inverse_kinematics(*v, self.params))
        self._last_cmd_s = time.monotonic()
        self._zeroed = False

    def _on_latch(self, request, response):
        with self.driver.lock:
            configured = self.driver.link.configured
        if not configured:
            response.success = False
            response.message = f'link {self.driver.link.state.value}: the MCU cannot be commanded now'
            return response
        self.driver.set_latch(LatchCommand.ENGAGE if request.data else LatchCommand.RELEASE)
        response.success = True
        sensed = ('no latch sensor' if self.latch_pub is None else
                  f'sensed {"engaged" if self._latch_engaged else "not engaged"} so far (see latch_engaged)')
        response.message = f'latch {"engage" if request.data else "release"} commanded; {sensed}'
        return response

    def _watch_cmd_vel(self) -> None:
        if not self._zeroed and time.monotonic() - self._last_cmd_s > self.cmd_timeout_s:
            self.driver.set_wheel_speeds((0.0, 0.0, 0.0))
            self._zeroed = True

    # STATE frames -> odom, wheel_states, imu (called on the link thread) -------------------------
    def _on_update(self, u: OdometryUpdate) -> None:
        try:
            engaged = bool(u.state.latch & LatchState.ENGAGED)     # the switch, not ACTUATOR_ON
            if self.latch_pub is not None and engaged != self._latch_engaged:
                self._latch_engaged = engaged
                self.latch_pub.publish(Bool(data=engaged))
            self._publish_update(u)
        except Exception as exc:  # the link thread must survive a publish failing at shutdown
            if rclpy.ok(context=self.context):
                self.get_logger().error(f'publishing odometry failed: {exc}', throttle_duration_sec=1.0)

    def _publish_update(self, u: OdometryUpdate) -> None:
        # The gyro is reported as the mean rate since the previous imu message (as mock_bridge does),
        # weighted by the MCU time each STATE frame covers, including the frames not published.
        if u.dt_s > 0:
            self._gyro_angle += u.gyro_z_rad_s * u.dt_s
            self._gyro_period += u.dt_s
        now = time.monotonic()
        if now - self._last_publish_s < self._publish_period_s * 0.9:
            return
        self._last_publish_s = now
        # Stamped when the MCU took the readings (its clock mapped to ours), not when they arrived.
        ros_now = self.get_clock().now()
        stamp = (ros_now - Duration(nanoseconds=int(max(0.0, now - u.host_time_s) * 1e9))).to_msg()
        self.streams.odometry(stamp, u.pose, u.twist, self.driver.link.odometry.distance_m)
        self.streams.wheels(stamp, u.wheel_angles_rad, u.wheel_speeds_rad_s)
        self.frames.publish(stamp.sec, stamp.nanosec, [u.pose], [u.wheel_angles_rad])
        if self._gyro_period > 0:
            self.streams.gyro(stamp, self._gyro_angle / self._gyro_period, GYRO_VARIANCE)
        self._gyro_angle = self._gyro_period = 0.0

    def _on_state(self, before: LinkState, after: LinkState) -> None:
        log = self.get_logger()
        text = f'link {before.value} -> {after.value} ({self.port})'
        if after in (LinkState.OK, LinkState.HANDSHAKE):
            log.info(text)
        else:
            log.warning(text)
        self._state_changed.set()

    # Diagnostics ---------------------------------------------------------------------------------
    def _diagnostics_on_change(self) -> None:
        if self._state_changed.is_set():
            self._state_changed.clear()
            self.diagnostics.publish()

    def _statuses(self) -> list[DiagnosticStatus]:
        if self.latch_pub is not None and self._latch_engaged is not None:
            self.latch_pub.publish(Bool(data=self._latch_engaged))
        with self.driver.lock:
            link = self.driver.link
            state = link.state
            s = link.stats
            values = {
                'state': state.value, 'port': self.port,
                'frames_ok': s.frames_ok, 'frames_bad': s.frames_bad,
                'bad_by_reason': ','.join(f'{k}={v}' for k, v in sorted(s.bad_by_reason.items())),
                'state_frames': s.state_frames, 'state_frames_missed': s.state_frames_missed,
                'commands_sent': s.commands_sent, 'hellos_sent': s.hellos_sent,
                'hellos_acked': s.hellos_acked, 'hellos_rejected': s.hellos_rejected,
                'mcu_reboots': s.mcu_reboots, 'stale_events': s.stale_events,
                'port_opens': s.port_opens, 'port_losses': s.port_losses,
                'mcu_bad_frames': s.mcu_bad_frames, 'mcu_watchdog_faults': s.mcu_watchdog_faults,
                'implausible_states': s.implausible_states,
                'bytes_in': s.bytes_in, 'bytes_out': s.bytes_out, 'bad_cmd_vel': self.bad_cmd_vel,
                'firmware_version': '' if link.firmware_version is None else
                f'{link.firmware_version >> 8}.{link.firmware_version & 0xFF}',
                'device_id': '' if link.device_id is None else f'0x{link.device_id:08x}',
                'last_error': self.driver.transport.last_error,
            }
        message = {LinkState.OK: 'link OK', LinkState.HANDSHAKE: 'waiting for HELLO_ACK',
                   LinkState.STALE: 'link stale: no valid state frame, motors commanded zero',
                   LinkState.DISCONNECTED: 'serial port not open'}[state]
        robot = self.get_namespace().strip('/') or 'robot'
        return [status(self, 'serial_bridge', 'link', _LEVEL[state], message, robot, values)]

    def shutdown_hook(self) -> None:
        """Stop the wheels, then the link (the MCU's watchdog would brake anyway)."""
        try:
            self.driver.set_wheel_speeds((0.0, 0.0, 0.0))
            time.sleep(0.03)
        finally:
            self.driver.stop()


def main(argv=None) -> int:
    return run_node(SerialBridge, argv)


if __name__ == '__main__':
    raise SystemExit(main())
