"""mock_bridge: the plant simulator as a node, standing in for the STM32 and the robot.

Topics, per robot (relative to the robot's namespace):
  cmd_vel       in   geometry_msgs/Twist     body-frame twist [m/s, rad/s]; stale after cmd_timeout_s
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
One process can host many robots (parameter ``robots``), stepped together by one timer, which is how
this scales on a small machine. With ``robots`` empty it hosts one robot named by its namespace.

Parameters: robots (string[]), initial_poses (double[], x, y, theta per robot, map frame),
noise_profile, seed, publish_rate_hz, cmd_timeout_s, speed_scales (double[], live).
The odom frame of each robot starts at its initial pose, so odom and map agree at start.
"""
from __future__ import annotations

import math
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from omnifleet_interfaces.msg import FiducialSighting as FiducialSightingMsg
from sensor_msgs.msg import Imu, JointState

from omnifleet_core.estimation.measurements import FiducialSighting, GyroSample
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics, saturate_wheel_speeds
from omnifleet_core.odometry import WheelOdometry
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim import FleetPlant
from omnifleet_core.sim.sensors import FleetSensors
from omnifleet_ros.conversions import frame_prefix, yaw_to_quaternion
from omnifleet_ros.node_runner import run_node

WHEEL_NAMES = ('wheel1', 'wheel2', 'wheel3')


def _descriptor(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text)


def fill_odometry(msg: Odometry, pose: Pose2D, twist: tuple[float, float, float],
                  pos_var: float, yaw_var: float) -> None:
    msg.pose.pose.position.x = float(pose.x)
    msg.pose.pose.position.y = float(pose.y)
    msg.pose.pose.orientation = yaw_to_quaternion(pose.theta)
    cov = [0.0] * 36
    cov[0] = cov[7] = pos_var
    cov[14] = cov[21] = cov[28] = 1e6          # z, roll, pitch: not estimated
    cov[35] = yaw_var
    msg.pose.covariance = cov
    msg.twist.twist.linear.x = float(twist[0])
    msg.twist.twist.linear.y = float(twist[1])
    msg.twist.twist.angular.z = float(twist[2])


class _Robot:
    def __init__(self, node: Node, name: str, prefix: str, frame: str, pose: Pose2D):
        self.name = name
        self.frame = frame
        self.odometry = WheelOdometry(DEFAULT_ROBOT, pose)
        self.last_cmd_time = -math.inf
        self.last_counts: np.ndarray | None = None
        self.bad_commands = 0
        self.odom_pub = node.create_publisher(Odometry, f'{prefix}odom', 10)
        self.truth_pub = node.create_publisher(Odometry, f'{prefix}ground_truth', 10)
        self.wheel_pub = node.create_publisher(JointState, f'{prefix}wheel_states', 10)
        self.imu_pub = node.create_publisher(Imu, f'{prefix}imu', 10)
        self.fiducial_pub = node.create_publisher(FiducialSightingMsg, f'{prefix}fiducials', 10)


class MockBridge(Node):
    def __init__(self):
        super().__init__('mock_bridge')
        robots = self.declare_parameter(
            'robots', Parameter.Type.STRING_ARRAY,
            _descriptor('robot names hosted by this process; empty = one robot, this namespace')
        ).value or []
        poses = list(self.declare_parameter(
            'initial_poses', Parameter.Type.DOUBLE_ARRAY,
            _descriptor('x [m], y [m], theta [rad] per robot in the map frame')).value or [])
        profile = self.declare_parameter('noise_profile', 'realistic',
                                         _descriptor('plant noise profile (ideal, realistic)')).value
        seed = self.declare_parameter('seed', 0, _descriptor('simulator random seed')).value
        rate = self.declare_parameter('publish_rate_hz', 50.0,
                                      _descriptor('odometry publish and plant step rate [Hz]')).value
        self.cmd_timeout_s = self.declare_parameter(
            'cmd_timeout_s', 0.5, _descriptor('stop the wheels when cmd_vel is older [s]')).value
        scales = self.declare_parameter(
            'speed_scales', Parameter.Type.DOUBLE_ARRAY,
            _descriptor('per-robot factor on the motors\' actual speed (live)')).value or []
        single = not robots
        if single:
            robots = [self.get_namespace().strip('/') or 'robot']
        if not poses:
            poses = [0.0] * (3 * len(robots))
        if len(poses) != 3 * len(robots):
            raise ValueError(f'initial_poses: need 3 numbers (x, y, theta) per robot, '
                             f'{3 * len(robots)} for {len(robots)} robots; got {len(poses)}')
        if not (rate > 0):
            raise ValueError(f'publish_rate_hz: must be > 0, got {rate}')
        start = [Pose2D(*poses[3 * i:3 * i + 3]) for i in range(len(robots))]
        self.plant = FleetPlant(start, profile, seed=seed)
        # Gyro and camera; the encoder counts are read at each tick (wheel_states).
        self.sensors = FleetSensors(self.plant, encoder_rate_hz=0.0)
        p = self.plant.profile
        self._gyro_density = p.gyro_noise_density_rad_s_sqrt_hz
        self.robots: list[_Robot] = []
        for i, name in enumerate(robots):
            prefix = '' if single else f'{name}/'
            frame = frame_prefix(self.get_namespace()) if single else f'{name}/'
            robot = _Robot(self, name, prefix, frame, start[i])
            self.create_subscription(Twist, f'{prefix}cmd_vel',
                                     lambda msg, i=i: self._on_cmd_vel(i, msg), 10)
            self.robots.append(robot)
        self.add_on_set_parameters_callback(self._on_parameters)
        self._apply_speed_scales(scales)
        self._last_step = time.monotonic()
        self._clock_origin_ns = self.get_clock().now().nanoseconds
        self.create_timer(1.0 / rate, self._tick)
        self.get_logger().info(f'simulating {len(robots)} robot(s) {robots} with noise profile '
                               f'{profile!r}, seed {seed}')

    def _apply_speed_scales(self, scales) -> None:
        scales = list(scales)
        if scales and len(scales) != len(self.robots):
            raise ValueError(f'speed_scales: need one per robot ({len(self.robots)}), got {len(scales)}')
        if any(not (s >= 0 and math.isfinite(s)) for s in scales):
            raise ValueError('speed_scales: each must be a finite number >= 0')
        self.plant.speed_scale[:] = scales if scales else 1.0

    def _on_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'speed_scales':
                try:
                    self._apply_speed_scales(p.value or [])
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_cmd_vel(self, index: int, msg: Twist) -> None:
        robot = self.robots[index]
        v = (msg.linear.x, msg.linear.y, msg.angular.z)
        if not all(math.isfinite(c) for c in v):
            robot.bad_commands += 1
            self.plant.stop(index)
            self.get_logger().warning(f'{robot.name}: dropped a non-finite cmd_vel {v} '
                                      f'({robot.bad_commands} so far); wheels stopped',
                                      throttle_duration_sec=1.0)
            return
        wheels = saturate_wheel_speeds(inverse_kinematics(*v, DEFAULT_ROBOT), params=DEFAULT_ROBOT)
        self.plant.command(index, wheels)
        robot.last_cmd_time = time.monotonic()

    def _tick(self) -> None:
        now = time.monotonic()
        dt = min(now - self._last_step, 0.2)   # a stalled process does not teleport the robots
        self._last_step = now
        for i, robot in enumerate(self.robots):
            if now - robot.last_cmd_time > self.cmd_timeout_s:
                self.plant.stop(i)
        self.plant.step(dt)
        # Stamps on the simulated robot's clock (its plant time from a fixed origin), so intervals
        # between stamps are the intervals the sensors measured, even when this process stalls.
        stamp = Time(nanoseconds=self._clock_origin_ns
                     + int(round(self.plant.time_s * 1e9))).to_msg()
        rad_per_count = 2.0 * math.pi / DEFAULT_ROBOT.counts_per_rev
        for i, robot in enumerate(self.robots):
            counts = self.plant.encoder_counts(i)
            pose = robot.odometry.update(counts, dt)
            d = robot.odometry.distance_m
            odom = Odometry()
            odom.header.stamp = stamp
            odom.header.frame_id = f'{robot.frame}odom'
            odom.child_frame_id = f'{robot.frame}base_link'
            # Encoder-only drift: about 1 % of distance in position, 3 deg per metre in heading.
            fill_odometry(odom, pose, robot.odometry.twist, (1e-3 + 0.01 * d) ** 2,
                          (1e-3 + 0.05 * d) ** 2)
            robot.odom_pub.publish(odom)
            truth = Odometry()
            truth.header.stamp = stamp
            truth.header.frame_id = 'map'
            truth.child_frame_id = f'{robot.frame}base_link'
            fill_odometry(truth, self.plant.true_pose(i), (0.0, 0.0, 0.0), 0.0, 0.0)
            robot.truth_pub.publish(truth)
            js = JointState()
            js.header.stamp = stamp
            js.name = [f'{robot.frame}{w}' for w in WHEEL_NAMES]
            counts = np.asarray(counts, dtype=float)
            js.position = [float(c * rad_per_count) for c in counts]
            if robot.last_counts is not None and dt > 0:
                js.velocity = [float(v) for v in (counts - robot.last_counts) * rad_per_count / dt]
            else:
                js.velocity = [0.0, 0.0, 0.0]
            robot.last_counts = counts
            robot.wheel_pub.publish(js)
            self._publish_sensors(i, robot, stamp)

    def _publish_sensors(self, index: int, robot: _Robot, stamp) -> None:
        """The gyro and camera measurements of this tick, stamped on the ROS clock."""
        now_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        plant_now = self.plant.time_s

        def to_stamp(t_plant: float):
            ns = now_ns - int(round((plant_now - t_plant) * 1e9))
            return Time(nanoseconds=ns).to_msg()
        angle, period, last_t = 0.0, 0.0, None
        for m in self.sensors.take(index):
            if isinstance(m, GyroSample):
                angle += m.rate_rad_s * m.period_s
                period += m.period_s
                last_t = m.t_s
            elif isinstance(m, FiducialSighting):
                msg = FiducialSightingMsg(stamp=to_stamp(m.t_s), col=m.col, row=m.row,
                                          x_m=m.x_m, y_m=m.y_m, theta_rad=m.theta_rad)
                robot.fiducial_pub.publish(msg)
        if last_t is not None and period > 0:
            imu = Imu()
            # Stamped with the tick, like wheel_states: the message stands for the interval since
            # the previous one (its samples end at most one gyro period earlier).
            imu.header.stamp = stamp
            imu.header.frame_id = f'{robot.frame}base_link'
            imu.orientation_covariance[0] = -1.0              # no orientation estimate
            imu.linear_acceleration_covariance[0] = -1.0      # not simulated
            imu.angular_velocity.z = angle / period
            # White noise of a mean over `period`; the bias (turn-on, random walk) comes on top.
            imu.angular_velocity_covariance[8] = self._gyro_density ** 2 / period
            robot.imu_pub.publish(imu)

    def shutdown_hook(self) -> None:
        for i in range(len(self.robots)):
            self.plant.stop(i)


def main(argv=None) -> int:
    return run_node(MockBridge, argv)


if __name__ == '__main__':
    raise SystemExit(main())
