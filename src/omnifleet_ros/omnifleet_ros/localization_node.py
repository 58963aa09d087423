"""localization: the fused pose of each robot in the map frame (encoders + gyro + floor fiducials).

Topics, per robot (relative to the robot's namespace):
  wheel_states       in   sensor_msgs/JointState   wheel angles [rad] (cumulative encoder counts)
  imu                in   sensor_msgs/Imu          z gyro rate [rad/s]: the mean since the last one
  fiducials          in   omnifleet_interfaces/FiducialSighting  floor codes (stamped at the frame)
  localization/pose  out  nav_msgs/Odometry        fused pose, frame ``map``, child
                                                   ``<robot>/base_link``, with the filter's pose
                                                   covariance (x, y, yaw); twist from the encoders;
                                                   ``pose_rate_hz`` (25) a second of filter time,
                                                   at most one per wheel reading; and its fleet
                                                   copy localization/pose/fleet (10 Hz,
                                                   omnifleet_ros.pose_stream)
  odom               in   nav_msgs/Odometry        the bridge's wheel odometry (for map -> odom;
                                                   taken only while /tf has a subscriber)
And for all its robots together: /tf (20 Hz, one tf2_msgs/TFMessage): map -> <robot>/odom, the
correction that composed with the bridge's odom -> base_link gives the fused pose, stamped with the
fused pose's stamp (the odometry of that same stamp); /diagnostics (1 Hz, and at once when a robot's
wheel_states stop or return): the filter's health, uncertainty and last re-localization.
The filter is omnifleet_core.estimation.LocalizationFilter; its noise model comes from the noise
profile named by ``noise_profile`` (the realistic one holds the sensors' datasheet figures) and the
wheel radius scales may start from ``calibration_file`` (``omnifleet calibrate`` output). Timestamps
of the messages are the filter's clock. A wheel reading waits (up to ``gyro_wait_s``) for the gyro
message covering its time so that both describe the same interval. Parameters: robots (string[]),
initial_poses (double[], x, y, theta per robot, map frame), noise_profile, calibration_file,
gyro_wait_s, pose_rate_hz, state_file. ``navigate_server`` follows the fused pose with ``pose_topic:=localization/pose``.

Restarts: with ``state_file`` (the launcher gives one) the node writes, every STATE_PERIOD_S, each
robot's estimate with the encoder counts it was taken at (and the gyro bias and wheel radius
scales); a node started with an existing file starts each filter there, baselined on those counts,
so the first wheel reading after the restart carries the motion made while it was down (the
robot's encoders kept counting): the estimate goes on from where the robot is, not from
initial_poses. The fused covariance starts over at the filter's initial one.

Latched pairs: ``/fleet/couplings`` (omnifleet_interfaces/Couplings, from dock_coordinator) names the
docked pairs. While a robot is latched its own wheels do not tell how it moves (wheels that disagree
with the pair's one rigid motion slip against the latch; followed, they turned the fused heading of
the demo's robot1 by 30 deg in a 4 m carry), so its filter is fed instead the increments of the
pair's least-squares rigid motion of all six wheels (omnifleet_core.docking.LatchedMemberWheels; the
peer's ``/<peer>/wheel_states`` is followed for it), with its own gyro and fiducials as always.
"""
from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
from nav_msgs.msg import Odometry
from omnifleet_interfaces.msg import Couplings
from omnifleet_interfaces.msg import FiducialSighting as FiducialSightingMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from tf2_msgs.msg import TFMessage

from omnifleet_core.docking import CoupledBody, LatchedMemberWheels
from omnifleet_core.estimation import (EncoderSample, FiducialSighting, LocalizationFilter,
                                       config_for_profile)
from omnifleet_core.estimation.ordering import MeasurementOrderer, counts_from_wheel_angles
from omnifleet_core.estimation.sim_source import WheelCalibration
from omnifleet_core.geometry import Pose2D
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sampling import RateDivider
from omnifleet_core.sim.noise import load_noise_profile
from omnifleet_core.state_file import read_state, write_state
from omnifleet_core.description import planar_transform
from omnifleet_ros.conversions import frame_prefix
from omnifleet_ros.diagnostics import ERROR, OK, WARN, Diagnostics, status
from omnifleet_ros.hosted_robots import declare_initial_poses, declare_robots
from omnifleet_ros import qos
from omnifleet_ros.cdr import imu_yaw_rate_from_cdr, joint_positions_from_cdr
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.odometry_cdr import OdometryWriter
from omnifleet_ros.pose_inbox import odometry_pose_from_cdr
from omnifleet_ros.pose_stream import PosePublisher
from omnifleet_ros.tf_publishing import (LISTENER_CHECK_S, TF_TOPIC, TransformsWriter,
                                         correction, seconds_to_stamp)

POSE_TOPIC = 'localization/pose'
STATE_PERIOD_S = 0.1        # how often the state file is written [s]
# Fused poses a second (pose_rate_hz): the navigate servers' control ticks are 20 Hz and bring the pose
# forward on the 50 Hz odometry; the fleet planner and task dispatcher supervise at 10 Hz or less.
# One per wheel reading (50 Hz) was 150 deliveries a second per robot to those three.
POSE_RATE_HZ = 25.0
STATE_FIELDS = {'pose': 3, 't_s': 1, 'counts': 3, 'raw_minus_fed': 3, 'gyro_bias_rad_s': 1,
                'radius_scale': 3}
COUPLINGS_TOPIC = '/fleet/couplings'
TF_RATE_HZ = 20.0
WHEELS_TIMEOUT_S = 0.5      # no wheel_states for longer: the robot is not localized (ERROR)
UNCERTAIN_SIGMA_M = 0.05    # position sigma above this: WARN
RECENT_RELOCALIZATION_S = 10.0


class _Robot:
    def __init__(self, name: str, frame: str, pose: Pose2D, filt: LocalizationFilter,
                 gyro_wait_s: float, pose_rate: RateDivider):
        self.name = name
        self.frame = frame
        self.filter = filt
        self.orderer = MeasurementOrderer(gyro_wait_s)
        self.last_pose_t: float | None = None
        self.pose_rate = pose_rate          # which wheel readings' fused poses are published
        self.last_pose = pose
        self.pub = None
        self.writer = OdometryWriter('map', f'{frame}base_link')     # the fused pose's bytes
        self.raw_angles: np.ndarray | None = None   # last wheel_states positions [rad]
        self.fed_angles: np.ndarray | None = None   # what the filter was fed (cumulative) [rad]
        # While latched: the pair, this robot's rigid-motion wheels and the peer it is latched to.
        self.pair = ''
        self.peer = ''
        self.latched: LatchedMemberWheels | None = None
        self.primed = False
        self.saved: dict | None = None     # the newest estimate with its counts, for the state file
        # map -> odom: the bridge's odometry (serialized) and the latest fused poses, matched by stamp.
        self.odom_topic = ''
        self.odom_sub = None                       # while /tf has a subscriber
        self.odom_raw: deque = deque(maxlen=50)    # serialized, decoded at the TF tick
        self.odom_at: dict[float, Pose2D] = {}      # header stamp [s] -> odometry pose
        self.odom_order: deque = deque()
        self.fused: deque = deque(maxlen=20)     # (t [s], (sec, nanosec), pose)
        self.tf_stamp = None                     # stamp of the last map -> odom sent
        self.wheels_received = -math.inf         # monotonic time of the last wheel_states
        self.wheels_stale = True
        self.relocalized_at = -math.inf          # monotonic time of the last re-localization


class LocalizationNode(Node):
    def __init__(self):
        super().__init__('localization')
        robots, single = declare_robots(self, 'robots localized here; empty = this namespace')
        start_poses = declare_initial_poses(
            self, robots, 'start pose x [m], y [m], theta [rad] per robot, map frame')
        profile = self.declare_parameter(
            'noise_profile', 'realistic',
            ParameterDescriptor(description='noise profile whose sensor figures the filter assumes')
        ).value
        calibration_file = self.declare_parameter(
            'calibration_file', '',
            ParameterDescriptor(description='wheel calibration from omnifleet calibrate (optional)')
        ).value
        self.gyro_wait_s = self.declare_parameter(
            'gyro_wait_s', 0.2,
            ParameterDescriptor(description='longest wait of a wheel reading for its gyro [s]')).value
        pose_rate = self.declare_parameter(
            'pose_rate_hz', POSE_RATE_HZ,
            ParameterDescriptor(description='fused poses published per second (at most one per '
                                            'wheel reading) [Hz]')).value
        try:
            RateDivider(pose_rate)
        except ValueError as exc:
            raise ValueError(f'pose_{exc}') from None
        self.state_file = self.declare_parameter(
            'state_file', '',
            ParameterDescriptor(description='estimates kept for a restart (read at start when it '
                                            'exists, written every 0.1 s); empty = none')).value
        saved = read_state(self.state_file, robots, STATE_FIELDS) if self.state_file else None
        self._last_save = -math.inf
        config = config_for_profile(load_noise_profile(profile), DEFAULT_ROBOT)
        options = {}
        if calibration_file:
            cal = WheelCalibration.load(calibration_file)
            options = {'radius_scale': cal.radius_scale, 'radius_scale_sigma': cal.radius_scale_sigma}
        self.robots: list[_Robot] = []
        for i, name in enumerate(robots):
            prefix = '' if single else f'{name}/'
            frame = frame_prefix(self.get_namespace()) if single else f'{name}/'
            start = start_poses[i]
            if saved is None:
                # The clock starts with the first wheel reading (counts=None: it is the baseline).
                filt = LocalizationFilter(start, 0.0, config, **options)
            else:
                st = saved[name]
                start = Pose2D(*st['pose'])
                filt = LocalizationFilter(start, st['t_s'][0], config, counts=tuple(st['counts']),
                                          **{**options, 'radius_scale': tuple(st['radius_scale'])},
                                          gyro_bias_rad_s=st['gyro_bias_rad_s'][0])
            robot = _Robot(name, frame, start, filt, self.gyro_wait_s, RateDivider(pose_rate))
            if saved is not None:
                # The filter's counts baseline, as the wheel angles they came from.
                fed = np.array(saved[name]['counts'], dtype=float) * (
                    2.0 * math.pi / DEFAULT_ROBOT.counts_per_rev)
                robot.fed_angles = fed
                robot.raw_angles = fed + np.array(saved[name]['raw_minus_fed'], dtype=float)
            robot.pub = PosePublisher(self, f'{prefix}{POSE_TOPIC}', 'pose')   # and its fleet copy
            # Raw: each message is read straight from its bytes (omnifleet_ros.cdr).
            qos.subscription(self, JointState, f'{prefix}wheel_states', 'wheel_states', 'localization',
                             lambda data, r=robot: self._on_wheels(r, *joint_positions_from_cdr(data)),
                             raw=True)
            qos.subscription(self, Imu, f'{prefix}imu', 'imu', 'localization',
                             lambda data, r=robot: self._on_imu(r, *imu_yaw_rate_from_cdr(data)),
                             raw=True)
            qos.subscription(self, FiducialSightingMsg, f'{prefix}fiducials', 'fiducials',
                             'localization', lambda m, r=robot: self._on_fiducial(r, m))
            robot.odom_topic = f'{prefix}odom'
            self.robots.append(robot)
        self.by_name = {r.name: r for r in self.robots}
        self.wheel_angles: dict[str, np.ndarray] = {}      # latest of each robot (own and peers)
        self._peer_subscriptions: dict[str, object] = {}
        qos.subscription(self, Couplings, COUPLINGS_TOPIC, 'couplings', 'localization',
                         self._on_couplings)
        self.tf_pub = qos.publisher(self, TFMessage, TF_TOPIC, 'tf')
        self._tf_writers: dict[tuple, TransformsWriter] = {}
        self._tf_listened, self._tf_checked, self._tf_sent = False, -math.inf, -math.inf
        # TF and the 1 Hz diagnostics go out from the pose path (_publish): under a flood of
        # measurements this executor runs timers late, so a timer only watches for wheel_states
        # that stop (then nothing else competes with it).
        self.diagnostics = Diagnostics(self, self._statuses)
        self.create_timer(0.1, self._watch_wheels)
        self.get_logger().info(f'localizing {len(robots)} robot(s) {robots} (filter model '
                               f'{profile!r}{", calibration " + calibration_file if calibration_file else ""})')
        if saved is not None:
            self.get_logger().warning(
                f'resumed from {self.state_file}: '
                + ', '.join(f'{r.name} at ({r.filter.pose.x:.3f}, {r.filter.pose.y:.3f}, '
                            f'{r.filter.pose.theta:.3f})' for r in self.robots))

    # Callbacks -----------------------------------------------------------------------------------
    def _on_wheels(self, robot: _Robot, t_s: float, positions: tuple[float, ...]) -> None:
        if len(positions) != 3 or not all(math.isfinite(a) for a in positions):
            self.get_logger().warning(f'{robot.name}: dropped a wheel_states message without 3 '
                                      f'finite positions', throttle_duration_sec=1.0)
            return
        angles = np.array(positions, dtype=float)
        self.wheel_angles[robot.name] = angles
        robot.wheels_received = time.monotonic()
        if robot.raw_angles is None:
            robot.fed_angles = angles.copy()
        else:
            peer = self.wheel_angles.get(robot.peer) if robot.latched is not None else None
            if peer is not None:
                if not robot.primed:             # the rigid motion starts at the previous reading
                    robot.latched.increment(robot.raw_angles, peer)
                    robot.primed = True
                robot.fed_angles = robot.fed_angles + robot.latched.increment(angles, peer)
            else:
                if robot.latched is not None:
                    self.get_logger().warning(f'{robot.name}: latched to {robot.peer}, but no '
                                              f'/{robot.peer}/wheel_states yet: own wheels used',
                                              throttle_duration_sec=1.0)
                robot.fed_angles = robot.fed_angles + (angles - robot.raw_angles)
        robot.raw_angles = angles
        robot.orderer.add_encoders(t_s, counts_from_wheel_angles(robot.fed_angles,
                                                            DEFAULT_ROBOT.counts_per_rev))
        self._feed(robot)

    def _on_peer_wheels(self, name: str, positions: tuple[float, ...]) -> None:
        if len(positions) == 3 and all(math.isfinite(a) for a in positions):
            self.wheel_angles[name] = np.array(positions, dtype=float)

    def _on_couplings(self, msg: Couplings) -> None:
        """Switch each robot of this node to (or back from) the rigid motion of its pair."""
        membership = {}
        for c in msg.pairs:
            body = CoupledBody.from_relative(Pose2D(c.b_in_a_x_m, c.b_in_a_y_m, c.b_in_a_theta_rad),
                                             DEFAULT_ROBOT)
            membership[c.robot_a] = (c.name, 0, c.robot_b, body)
            membership[c.robot_b] = (c.name, 1, c.robot_a, body)
        for robot in self.robots:
            entry = membership.get(robot.name)
            if entry is None:
                if robot.latched is not None:
                    self.get_logger().info(f'{robot.name}: released from {robot.pair}; localized on '
                                           f'its own wheels again')
                robot.latched, robot.pair, robot.peer, robot.primed = None, '', '', False
                continue
            pair, member, peer, body = entry
            if robot.pair == pair:
                continue
            # Wheel radius scales as the filters know them at latch (the peer's, if localized here),
            # held while latched: the fit is then on ground displacements, as the motion is.
            own_scale = robot.filter.radius_scale
            peer_scale = self.by_name[peer].filter.radius_scale if peer in self.by_name else (1.0,) * 3
            robot.latched = LatchedMemberWheels(body, member, own_scale, peer_scale)
            robot.pair, robot.peer, robot.primed = pair, peer, False
            if peer not in self.by_name and peer not in self._peer_subscriptions:
                self._peer_subscriptions[peer] = qos.subscription(
                    self, JointState, f'/{peer}/wheel_states', 'wheel_states', 'peer',
                    lambda data, n=peer: self._on_peer_wheels(n, joint_positions_from_cdr(data)[1]),
                    raw=True)
            self.get_logger().info(f'{robot.name}: latched in {pair}; localized on the pair\'s '
                                   f'rigid motion (its wheels and {peer}\'s)')

    def _on_imu(self, robot: _Robot, t_s: float, rate_rad_s: float) -> None:
        robot.orderer.add_gyro(t_s, rate_rad_s)
        self._feed(robot)

    def _on_fiducial(self, robot: _Robot, msg: FiducialSightingMsg) -> None:
        t_s = msg.stamp.sec + msg.stamp.nanosec * 1e-9
        robot.orderer.add_fiducial(FiducialSighting(t_s, msg.col, msg.row, msg.x_m, msg.y_m,
                                                    msg.theta_rad))
        self._feed(robot)

    # Processing ----------------------------------------------------------------------------------
    def _feed(self, robot: _Robot) -> None:
        f = robot.filter
        for m in robot.orderer.ready():
            resets = f.stats.relocalizations
            f.add(m)
            if f.stats.relocalizations > resets:
                robot.relocalized_at = time.monotonic()
                (col, row), moved_m, turned_rad = f.last_relocalization
                self.get_logger().warning(
                    f'{robot.name}: lost, re-localized on code ({col}, {row}) and an earlier one '
                    f'that agrees with it: the estimate moved {moved_m * 1000:.0f} mm and '
                    f'{math.degrees(turned_rad):.1f} deg')
            if isinstance(m, EncoderSample):
                if robot.pose_rate.due(f.t_s):
                    self._publish(robot)
                if self.state_file:
                    robot.saved = {
                        'pose': [f.pose.x, f.pose.y, f.pose.theta], 't_s': [float(m.t_s)],
                        'counts': [float(c) for c in m.counts],
                        'raw_minus_fed': [float(v) for v in robot.raw_angles - robot.fed_angles],
                        'gyro_bias_rad_s': [f.gyro_bias_rad_s],
                        'radius_scale': [float(k) for k in f.radius_scale]}
        if self.state_file and time.monotonic() - self._last_save >= STATE_PERIOD_S \
                and all(r.saved is not None for r in self.robots):
            self._last_save = time.monotonic()
            write_state(self.state_file, {'robots': {r.name: r.saved for r in self.robots}})

    def _publish(self, robot: _Robot) -> None:
        f = robot.filter
        pose = f.pose
        t = f.t_s
        stamp = seconds_to_stamp(t)
        robot.fused.append((t, stamp, pose))
        vx = vy = wz = 0.0
        if robot.last_pose_t is not None and t > robot.last_pose_t:
            dt = t - robot.last_pose_t
            body = pose.relative_to(robot.last_pose)
            vx, vy, wz = body.x / dt, body.y / dt, body.theta / dt
        robot.last_pose, robot.last_pose_t = pose, t
        robot.pub.publish(robot.writer.serialize_covariance(
            stamp[0], stamp[1], pose.x, pose.y, pose.theta, vx, vy, wz, f.pose_covariance.tolist()),
            *stamp)
        now = time.monotonic()
        if now - self._tf_sent >= 1.0 / TF_RATE_HZ:
            self._tf_sent = now
            self._publish_tf(now)
        self.diagnostics.maybe_publish()

    # map -> odom and diagnostics -----------------------------------------------------------------
    @staticmethod
    def _correction(robot: _Robot):
        """(stamp, map -> odom) of the newest fused pose whose odometry (same stamp: the bridge
        stamps odom and wheel_states alike) is here; each odometry message is decoded once."""
        while robot.odom_raw:
            t, pose = odometry_pose_from_cdr(robot.odom_raw.popleft())
            robot.odom_at[t] = pose
            robot.odom_order.append(t)
            if len(robot.odom_order) > 50:      # 1 s at 50 Hz: more than the gyro wait
                robot.odom_at.pop(robot.odom_order.popleft(), None)
        for t, stamp, fused in reversed(robot.fused):
            if stamp == robot.tf_stamp:
                return None                    # nothing newer than what was sent
            odom = robot.odom_at.get(t)
            if odom is not None:
                return stamp, correction(fused, odom)
        return None

    def _watch_wheels(self) -> None:
        now = time.monotonic()
        changed = False
        for robot in self.robots:
            stale = now - robot.wheels_received > WHEELS_TIMEOUT_S
            changed |= stale != robot.wheels_stale
            robot.wheels_stale = stale
        if changed:
            self.diagnostics.publish()

    def _follow_odometry(self, follow: bool) -> None:
        """Take the robots' odometry (for map -> odom) only while /tf has a subscriber: 50 messages
        a second per robot that nothing else here needs."""
        for robot in self.robots:
            if follow and robot.odom_sub is None:
                robot.odom_sub = qos.subscription(
                    self, Odometry, robot.odom_topic, 'odom', 'localization',
                    lambda data, r=robot: r.odom_raw.append(data), raw=True)
            elif not follow and robot.odom_sub is not None:
                self.destroy_subscription(robot.odom_sub)
                robot.odom_sub = None
                robot.odom_raw.clear()
                robot.odom_at.clear()
                robot.odom_order.clear()

    def _publish_tf(self, now: float) -> None:
        """One TFMessage: map -> odom of every robot with a newer fused pose."""
        if now - self._tf_checked >= LISTENER_CHECK_S:
            self._tf_checked = now
            listened = self.tf_pub.get_subscription_count() > 0
            if listened != self._tf_listened:
                self._follow_odometry(listened)
            self._tf_listened = listened
        if not self._tf_listened:
            return
        keys, stamps, transforms = [], [], []
        for k, robot in enumerate(self.robots):
            found = self._correction(robot)
            if found is None:
                continue
            robot.tf_stamp, c = found
            keys.append(k)
            stamps.append(found[0])
            transforms.append(planar_transform(c.x, c.y, c.theta))
        if not keys:
            return
        key = tuple(keys)
        writer = self._tf_writers.get(key)
        if writer is None:
            writer = self._tf_writers[key] = TransformsWriter(
                [('map', f'{self.robots[k].frame}odom') for k in key])
        self.tf_pub.publish(writer.serialize(stamps, transforms))

    def _statuses(self):
        now = time.monotonic()
        out = []
        for robot in self.robots:
            f = robot.filter
            P = f.pose_covariance
            sigma_m = math.sqrt(max(0.0, float(P[0][0]) + float(P[1][1])))
            last = f.last_relocalization
            values = {'relocalizations': f.stats.relocalizations,
                      'last_relocalization': (f'code ({last[0][0]}, {last[0][1]}), moved '
                                              f'{last[1] * 1000:.0f} mm, '
                                              f'{math.degrees(last[2]):.1f} deg') if last else 'none',
                      'sigma_xy_mm': f'{sigma_m * 1000:.1f}',
                      'sigma_yaw_deg': f'{math.degrees(math.sqrt(max(0.0, float(P[2][2])))):.2f}',
                      'fiducials_accepted': f.stats.fiducials_accepted,
                      'fiducials_rejected': f.stats.fiducials_rejected,
                      'wheel_states_age_s': f'{now - robot.wheels_received:.2f}',
                      'latched_in': robot.pair or 'none'}
            if robot.wheels_stale:
                level, text = ERROR, (f'no wheel_states for {now - robot.wheels_received:.1f} s: '
                                      f'not localized' if robot.raw_angles is not None
                                      else 'no wheel_states yet')
            elif sigma_m > UNCERTAIN_SIGMA_M:
                level, text = WARN, f'uncertain: position sigma {sigma_m * 1000:.0f} mm'
            elif now - robot.relocalized_at < RECENT_RELOCALIZATION_S:
                level, text = WARN, f're-localized {now - robot.relocalized_at:.0f} s ago'
            else:
                level, text = OK, 'localized'
            out.append(status(self, 'localization', 'filter', level, text, robot.name, values))
        return out


def main(argv=None) -> int:
    return run_node(LocalizationNode, argv, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
