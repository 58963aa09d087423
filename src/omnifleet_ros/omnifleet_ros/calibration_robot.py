"""``CalibrationRobot`` over ROS topics: drives any robot whose bridge speaks the omnifleet topics.

Publishes ``cmd_vel`` (geometry_msgs/Twist, repeated at 20 Hz so the bridge's command timeout does not
stop it) and collects ``wheel_states`` (sensor_msgs/JointState), ``imu`` (sensor_msgs/Imu) and, when
the robot has a floor camera, ``fiducials`` (omnifleet_interfaces/FiducialSighting), all relative to
the robot's namespace. The same calls work against ``bridge`` (hardware) and ``mock_bridge``.
Time is the messages' stamps; ``advance`` waits in wall time while spinning.
"""
from __future__ import annotations

import time

import rclpy
from geometry_msgs.msg import Twist
from omnifleet_interfaces.msg import FiducialSighting as FiducialSightingMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Imu, JointState

from omnifleet_core.estimation.measurements import EncoderSample, FiducialSighting, Measurement
from omnifleet_core.estimation.ordering import MeasurementOrderer, counts_from_wheel_angles
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_ros import qos


def _stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class RosCalibrationRobot:
    """One robot (``namespace``, e.g. ``/robot1``) in its own ROS context; ``close()`` when done."""

    def __init__(self, namespace: str, params: RobotParams = DEFAULT_ROBOT,
                 domain_id: int | None = None):
        self.params = params
        self.context = Context()
        rclpy.init(context=self.context, **({} if domain_id is None else {'domain_id': domain_id}))
        self.node = rclpy.create_node('omnifleet_calibrate', namespace=namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.orderer = MeasurementOrderer()
        self._ready: list[Measurement] = []
        self._first: EncoderSample | None = None
        self._twist = Twist()
        self.cmd_pub = qos.publisher(self.node, Twist, 'cmd_vel', 'cmd_vel')
        qos.subscription(self.node, JointState, 'wheel_states', 'wheel_states', 'calibration',
                         self._on_wheels)
        qos.subscription(self.node, Imu, 'imu', 'imu', 'calibration', self._on_imu)
        qos.subscription(self.node, FiducialSightingMsg, 'fiducials', 'fiducials', 'calibration',
                         self._on_fiducial)
        self.node.create_timer(0.05, lambda: self.cmd_pub.publish(self._twist))

    # Topic callbacks ----------------------------------------------------------------------------
    def _on_wheels(self, msg: JointState) -> None:
        if len(msg.position) != 3:
            return
        t = _stamp_s(msg.header.stamp)
        counts = counts_from_wheel_angles(msg.position, self.params.counts_per_rev)
        if self._first is None:
            self._first = EncoderSample(t, counts)          # the baseline: not fed again
            return
        self.orderer.add_encoders(t, counts)
        self._ready += self.orderer.ready()

    def _on_imu(self, msg: Imu) -> None:
        self.orderer.add_gyro(_stamp_s(msg.header.stamp), msg.angular_velocity.z)
        self._ready += self.orderer.ready()

    def _on_fiducial(self, msg: FiducialSightingMsg) -> None:
        if self._first is not None:
            self.orderer.add_fiducial(FiducialSighting(_stamp_s(msg.stamp), msg.col, msg.row,
                                                       msg.x_m, msg.y_m, msg.theta_rad))
            self._ready += self.orderer.ready()

    # CalibrationRobot ---------------------------------------------------------------------------
    def command(self, vx: float, vy: float, wz: float) -> None:
        self._twist = Twist()
        self._twist.linear.x, self._twist.linear.y, self._twist.angular.z = \
            float(vx), float(vy), float(wz)
        self.cmd_pub.publish(self._twist)

    def advance(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def take(self) -> list[Measurement]:
        out, self._ready = self._ready, []
        return [m for m in out if m.t_s > self._first.t_s] if self._first else out

    def start_state(self, timeout_s: float = 20.0) -> tuple[float, tuple[float, float, float]]:
        """Wait for the robot's first wheel reading: (its time, its counts)."""
        end = time.monotonic() + timeout_s
        while self._first is None:
            if time.monotonic() > end:
                raise TimeoutError(f'no wheel_states from {self.node.get_namespace()} within '
                                   f'{timeout_s} s: is its bridge running?')
            self.executor.spin_once(timeout_sec=0.05)
        self._ready = []
        return self._first.t_s, self._first.counts

    def close(self) -> None:
        self.cmd_pub.publish(Twist())
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
