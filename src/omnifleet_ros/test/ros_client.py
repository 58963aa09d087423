"""A small in-test ROS client: its own context and domain, blocking helpers with timeouts."""
from __future__ import annotations

import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import NavigateWaypoints
from omnifleet_interfaces.msg import Waypoint

from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.ros_session import RosSession


class RobotClient(RosSession):
    """Talks to one robot's navigate_waypoints server and watches its ground truth and cmd_vel."""

    def __init__(self, domain_id: int, robot: str = 'robot1'):
        super().__init__('test_client', domain_id)
        self.client = self.action_client(NavigateWaypoints, f'/{robot}/navigate_waypoints')
        self.truth = []          # (monotonic time, Pose2D)
        self.feedback = []
        self.feedback_times: list[float] = []     # time.monotonic() of each feedback's arrival
        self.node.create_subscription(Odometry, f'/{robot}/ground_truth',
                                      lambda m: self.truth.append((time.monotonic(),
                                                                   odometry_to_pose(m))), 50)
        self.cmd_vel: list[Twist] = []
        self.node.create_subscription(Twist, f'/{robot}/cmd_vel', self.cmd_vel.append, 50)

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        self.spin_while_not(lambda: self.client.server_is_ready() and self.truth
                            and self.node.count_publishers(
                                self.client._action_name + '/rejections') > 0,
                            timeout_s, 'robot not ready over DDS')
        self.spin_for(0.5)

    def fresh_truth(self, messages: int = 60, timeout_s: float = 10.0):
        """The ground truth as published after this call (Pose2D): ``messages`` more than the
        subscription's depth of 50 are received first, so a starved test's queue is behind it."""
        count = len(self.truth) + messages
        self.spin_while_not(lambda: len(self.truth) >= count, timeout_s,
                            f'{messages} more ground truth messages')
        return self.truth[-1][1]

    @staticmethod
    def goal(points, **fields) -> NavigateWaypoints.Goal:
        g = NavigateWaypoints.Goal()
        g.waypoints = [Waypoint(x=float(x), y=float(y), theta=float(t)) for x, y, t in points]
        for k, v in fields.items():
            setattr(g, k, v)
        return g

    def send(self, goal, timeout_s: float = 10.0):
        future = self.client.send_goal_async(goal, feedback_callback=self._on_feedback)
        return self.goal_response(future, timeout_s)

    def _on_feedback(self, message) -> None:
        self.feedback.append(message.feedback)
        self.feedback_times.append(time.monotonic())

    def result(self, handle, timeout_s: float):
        return self.goal_result(handle, timeout_s)

    def last_cmd_vel_is_zero(self) -> bool:
        """The last body twist sent to the robot (after a moment's spin for it to arrive) is zero."""
        self.spin_for(0.3)
        t = self.cmd_vel[-1] if self.cmd_vel else None
        return t is not None and (t.linear.x, t.linear.y, t.angular.z) == (0.0, 0.0, 0.0)

    def speed_since(self, t0: float) -> float:
        """Largest ground-truth speed [m/s] between successive samples after monotonic time t0."""
        samples = [(t, p) for t, p in self.truth if t >= t0]
        best = 0.0
        for (ta, a), (tb, b) in zip(samples, samples[1:]):
            if tb > ta:
                best = max(best, a.distance_to(b) / (tb - ta))
        return best
