"""The sensor streams of one robot's bridge, built in one place for the simulated and the serial
bridge: ``odom`` (nav_msgs/Odometry, frame <ns>/odom, child <ns>/base_link; and its fleet copy
``odom/fleet``, omnifleet_ros.pose_stream), ``wheel_states``
(sensor_msgs/JointState: wheel1..3 angle [rad] and speed [rad/s]) and ``imu`` (sensor_msgs/Imu: the
gyro's mean yaw rate [rad/s] over the interval since the previous message; no orientation, no
acceleration). Topics relative to ``prefix`` (a namespace, or '' for the node's own), QoS from
omnifleet_ros.qos.

Every message is written as CDR bytes (omnifleet_ros.odometry_cdr, omnifleet_ros.cdr.CdrTemplate:
rclpy's own bytes, without a Python message per publish), the odometry with the encoder-only
covariance of omnifleet_core.odometry.encoder_variances. With ``track_listeners`` (the simulator, which hosts many
robots) a stream nobody subscribes to is not built: the bridge calls :meth:`check_listeners` now and
then, and asks :meth:`listened` before it computes what only a subscriber would read.
"""
from __future__ import annotations

from sensor_msgs.msg import Imu, JointState

from omnifleet_core.description import WHEEL_NAMES
from omnifleet_core.geometry import Pose2D
from omnifleet_core.odometry import encoder_variances
from omnifleet_ros import qos
from omnifleet_ros.cdr import MARK_NANOSEC, MARK_SEC, CdrTemplate, marker
from omnifleet_ros.odometry_cdr import OdometryWriter
from omnifleet_ros.pose_stream import PosePublisher


class RobotStreams:
    """Publishers and reused messages of one robot's odom, wheel_states and imu."""

    def __init__(self, node, prefix: str, frame: str, track_listeners: bool = False):
        """``frame``: the robot's tf prefix ('robot1/' or '')."""
        self.track_listeners = track_listeners
        self.odom = PosePublisher(node, f'{prefix}odom', 'odom')     # and its fleet copy
        self.wheel_pub = qos.publisher(node, JointState, f'{prefix}wheel_states', 'wheel_states')
        self.imu_pub = qos.publisher(node, Imu, f'{prefix}imu', 'imu')
        self._odom = OdometryWriter(f'{frame}odom', f'{frame}base_link')
        wheels = JointState()
        wheels.header.stamp.sec, wheels.header.stamp.nanosec = MARK_SEC, MARK_NANOSEC
        wheels.name = [f'{frame}{w}' for w in WHEEL_NAMES]
        wheels.position = [marker(k) for k in range(3)]
        wheels.velocity = [marker(k) for k in range(3, 6)]
        self._wheels = CdrTemplate(wheels, 6)
        imu = Imu()
        imu.header.stamp.sec, imu.header.stamp.nanosec = MARK_SEC, MARK_NANOSEC
        imu.header.frame_id = f'{frame}base_link'
        imu.orientation_covariance[0] = -1.0              # no orientation estimate
        imu.linear_acceleration_covariance[0] = -1.0      # not measured
        imu.angular_velocity.z = marker(0)
        imu.angular_velocity_covariance[8] = marker(1)
        self._imu = CdrTemplate(imu, 2)
        self._listened: dict[int, bool] = {}
        self.publishers = [self.odom.pub, self.odom.fleet_pub, self.wheel_pub, self.imu_pub]
        self.check_listeners()

    def watch(self, *publishers) -> None:
        """Also track the subscribers of the bridge's other ``publishers`` (see :meth:`listened`)."""
        self.publishers.extend(publishers)
        self.check_listeners()

    def check_listeners(self) -> None:
        if not self.track_listeners:
            return
        for pub in self.publishers:
            self._listened[id(pub)] = pub.get_subscription_count() > 0

    def listened(self, pub) -> bool:
        """Whether ``pub`` had a subscriber at the last :meth:`check_listeners` (always, without
        ``track_listeners``)."""
        return self._listened.get(id(pub), True) if self.track_listeners else True

    def odometry(self, stamp, pose: Pose2D, twist, distance_m: float) -> None:
        """Wheel odometry: ``pose`` in the odom frame, ``twist`` (vx, vy [m/s], wz [rad/s]) in the
        body frame, ``distance_m`` travelled so far (the covariance grows with it)."""
        if not (self.listened(self.odom.pub) or self.listened(self.odom.fleet_pub)):
            return
        var_xy, var_yaw = encoder_variances(distance_m)
        self.odom.publish(self._odom.serialize(
            stamp.sec, stamp.nanosec, float(pose.x), float(pose.y), float(pose.theta),
            float(twist[0]), float(twist[1]), float(twist[2]), var_xy, var_yaw),
            stamp.sec, stamp.nanosec)

    def wheels(self, stamp, angles_rad, speeds_rad_s) -> None:
        if not self.listened(self.wheel_pub):
            return
        a1, a2, a3 = angles_rad
        w1, w2, w3 = speeds_rad_s
        self.wheel_pub.publish(self._wheels.serialize(
            stamp.sec, stamp.nanosec,
            (float(a1), float(a2), float(a3), float(w1), float(w2), float(w3))))

    def gyro(self, stamp, rate_rad_s: float, variance: float) -> None:
        """The gyro's mean yaw rate since the previous message and its variance [rad^2/s^2]."""
        if not self.listened(self.imu_pub):
            return
        self.imu_pub.publish(self._imu.serialize(stamp.sec, stamp.nanosec,
                                                 (float(rate_rad_s), float(variance))))
