"""A latched pair's bridge: the pair is a robot with its own cmd_vel and odom.

  /<pair>/cmd_vel  in   geometry_msgs/Twist      the pair's twist (from the navigate server that
                                                 serves /<pair>/navigate_waypoints)
  /<member>/cmd_vel out geometry_msgs/Twist      each member's twist: the pair's at the member's offset
                                                 (omnifleet_core/docking/coupled.py), saturated over
                                                 all six wheels, pre-compensated for the PWM dead zone
  /<pair>/odom     out  nav_msgs/Odometry        the pair's reference point (midway between the
                                                 centres, robot_a's heading), each tick while both
                                                 members' poses are fresh (and its fleet copy
                                                 /<pair>/odom/fleet, omnifleet_ros.pose_stream)

The pose: with a fused pose topic, the pair pose of the members' fused poses; on odometry only, the
least-squares fit of the six wheels (both members' wheel_states) for the translation and robot_a's z
gyro (``GyroFeed``, docking/gyro.py: bias learned while robot_a stands) for the rotation; without a
live gyro the wheels' rotation. Hosted by dock_coordinator from the latch to the undock.
"""
from __future__ import annotations

import math
import time
from typing import Callable

from geometry_msgs.msg import Twist
from sensor_msgs.msg import Imu

from omnifleet_core.docking import CoupledBody, GyroBias, PairOdometry, Standstill
from omnifleet_core.geometry import Pose2D
from omnifleet_ros import qos
from omnifleet_ros.cdr import imu_yaw_rate_from_cdr
from omnifleet_ros.odometry_cdr import OdometryWriter
from omnifleet_ros.pose_stream import PosePublisher


class GyroFeed:
    """One robot's z gyro (/<robot>/imu): its bias learned whenever the robot stands (its wheels
    still for 0.5 s), the bias-corrected rotation measured since it was last taken."""

    def __init__(self, node, robot: str, callback_group=None):
        self.bias = GyroBias()
        self.still = Standstill()
        self._messages: list[tuple[float, float]] = []      # (stamp [s], mean rate [rad/s])
        self._stamp = math.nan
        self.received_s = -math.inf                          # monotonic
        self._rotation = 0.0
        self.subscription = qos.subscription(node, Imu, f'/{robot}/imu', 'imu', 'dock', self._on_imu,
                                             callback_group=callback_group, raw=True)

    def _on_imu(self, data: bytes) -> None:
        self._messages.append(imu_yaw_rate_from_cdr(data))
        self.received_s = time.monotonic()
        del self._messages[:-100]

    def tick(self, now: float, wheel_angles) -> None:
        """Integrate the messages that came since the last tick."""
        standing = wheel_angles is not None and self.still.update(now, wheel_angles)
        for stamp, rate in self._messages:
            if math.isfinite(self._stamp):
                self._rotation += self.bias.rotation(rate, stamp - self._stamp, standing)
            self._stamp = stamp
        self._messages.clear()

    def live(self, timeout_s: float) -> bool:
        return time.monotonic() - self.received_s <= timeout_s

    def take_rotation(self) -> float:
        rotation, self._rotation = self._rotation, 0.0
        return rotation


class PairBridge:
    """The bridge of the latched pair ``name`` of members ``a`` and ``b`` (objects with ``name``,
    ``cmd_pub``, ``wheel_angles``, ``pose``; ``a.gyro``: its GyroFeed or None)."""

    def __init__(self, node, name: str, a, b, body: CoupledBody, dead_zone: float,
                 fused: bool, fresh: Callable[[object], bool], timeout_s: float,
                 callback_group=None):
        self.node, self.name, self.a, self.b, self.body = node, name, a, b, body
        self.dead_zone = dead_zone
        self.fused = fused
        self.fresh = fresh
        self.timeout_s = timeout_s
        self.forwarding = True            # its cmd_vel drives the members (off from an undock on)
        self.commanded_s = -math.inf      # when its last nonzero cmd_vel came [s, monotonic]
        self.odometry = PairOdometry(body, body.pair_pose_from_a(a.pose), a.wheel_angles or [0.0] * 3,
                                     b.wheel_angles or [0.0] * 3, in_radians=True)
        if a.gyro is not None:
            a.gyro.take_rotation()         # what it measured before the latch is not the pair's
        self.odom = PosePublisher(node, f'/{name}/odom', 'odom')      # and its fleet copy
        self.odom_writer = OdometryWriter('map' if fused else 'odom', f'{name}/base_link')
        self.cmd_sub = qos.subscription(node, Twist, f'/{name}/cmd_vel', 'cmd_vel', 'bridge',
                                        self._on_cmd, callback_group=callback_group)

    @property
    def gyro_live(self) -> bool:
        return self.a.gyro is not None and self.a.gyro.live(self.timeout_s)

    def _on_cmd(self, msg: Twist) -> None:
        """One commander per robot: while latched only this drives the members."""
        if not self.forwarding:
            return
        twist = (msg.linear.x, msg.linear.y, msg.angular.z)
        if any(twist):
            self.commanded_s = time.monotonic()
        ta, tb = self.body.member_commands(twist, self.dead_zone)
        for member, t in ((self.a, ta), (self.b, tb)):
            out = Twist()
            out.linear.x, out.linear.y, out.angular.z = t
            member.cmd_pub.publish(out)

    @property
    def pose(self) -> Pose2D:
        if self.fused and self.a.pose is not None and self.b.pose is not None:
            return self.body.pair_pose(self.a.pose, self.b.pose)
        return self.odometry.pose

    def tick(self) -> None:
        a, b = self.a, self.b
        if a.wheel_angles is None or b.wheel_angles is None:
            return
        rotation = a.gyro.take_rotation() if self.gyro_live else None
        self.odometry.update(a.wheel_angles, b.wheel_angles, rotation)
        if not (self.fresh(a) and self.fresh(b)):
            return          # no pose of the pair: its navigate server stops it
        stamp, pose = self.node.get_clock().now().to_msg(), self.pose
        self.odom.publish(self.odom_writer.serialize(
            stamp.sec, stamp.nanosec, pose.x, pose.y, pose.theta, 0.0, 0.0, 0.0, 1e-6, 1e-6),
            stamp.sec, stamp.nanosec)

    def stop(self) -> None:
        """Stop forwarding (an undock begins): both members get a zero twist."""
        self.forwarding = False
        self.a.cmd_pub.publish(Twist())
        self.b.cmd_pub.publish(Twist())

    def destroy(self) -> None:
        self.stop()
        self.node.destroy_subscription(self.cmd_sub)
        self.odom.destroy()

    def status_values(self) -> dict:
        values = {'driven': 'yes' if time.monotonic() - self.commanded_s < 1.0 else 'no',
                  'heading_from': f'gyro of {self.a.name}' if self.gyro_live else 'wheels'}
        if self.a.gyro is not None:
            g = self.a.gyro.bias
            values.update(gyro_bias_rad_s=f'{g.bias_rad_s:.6f}',
                          gyro_bias_sigma_rad_s=f'{g.sigma_rad_s:.6f}')
        return values
