"""A small in-test ROS client: its own context and domain, blocking helpers with timeouts."""
from __future__ import annotations

import time

import rclpy
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import NavigateWaypoints
from omnifleet_interfaces.msg import GoalRejection, Waypoint
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.msg_yaml import goal_fingerprint


class RobotClient:
    """Talks to one robot's navigate_waypoints server and watches its ground truth and cmd_vel."""

    def __init__(self, domain_id: int, robot: str = 'robot1'):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('test_client', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.client = ActionClient(self.node, NavigateWaypoints, f'/{robot}/navigate_waypoints')
        self.truth = []          # (monotonic time, Pose2D)
        self.rejections = []
        self.feedback = []
        self.node.create_subscription(Odometry, f'/{robot}/ground_truth',
                                      lambda m: self.truth.append((time.monotonic(),
                                                                   odometry_to_pose(m))), 50)
        self.node.create_subscription(GoalRejection, f'/{robot}/navigate_waypoints/rejections',
                                      self.rejections.append, 10)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def spin_until(self, future, timeout_s: float):
        end = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > end:
                raise TimeoutError(f'no answer within {timeout_s} s')
            self.executor.spin_once(timeout_sec=0.05)
        return future.result()

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while not (self.client.server_is_ready() and self.truth
                   and self.node.count_publishers(
                       self.client._action_name + '/rejections') > 0):
            if time.monotonic() > end:
                raise TimeoutError('robot not ready over DDS')
            self.executor.spin_once(timeout_sec=0.1)
        self.spin_for(0.5)

    @staticmethod
    def goal(points, **fields) -> NavigateWaypoints.Goal:
        g = NavigateWaypoints.Goal()
        g.waypoints = [Waypoint(x=float(x), y=float(y), theta=float(t)) for x, y, t in points]
        for k, v in fields.items():
            setattr(g, k, v)
        return g

    def send(self, goal, timeout_s: float = 10.0):
        future = self.client.send_goal_async(goal, feedback_callback=lambda f: self.feedback.append(
            f.feedback))
        return self.spin_until(future, timeout_s)

    def result(self, handle, timeout_s: float):
        return self.spin_until(handle.get_result_async(), timeout_s)

    def rejection_reason(self, goal, timeout_s: float = 3.0) -> str:
        digest = goal_fingerprint(goal)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for r in self.rejections:
                if r.goal_sha256 == digest:
                    return r.reason
            self.executor.spin_once(timeout_sec=0.05)
        raise TimeoutError('no rejection reason published for the goal')

    def speed_since(self, t0: float) -> float:
        """Largest ground-truth speed [m/s] between successive samples after monotonic time t0."""
        samples = [(t, p) for t, p in self.truth if t >= t0]
        best = 0.0
        for (ta, a), (tb, b) in zip(samples, samples[1:]):
            if tb > ta:
                best = max(best, a.distance_to(b) / (tb - ta))
        return best

    def close(self) -> None:
        self.client.destroy()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
