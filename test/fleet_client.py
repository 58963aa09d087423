"""An in-test client of the fleet: FleetMove goals, feedback with receive times, rejections, and a
collision watch on every robot's ground truth (the simulator's, never the planner's belief)."""
from __future__ import annotations

import math
import time

from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import FleetMove
from omnifleet_interfaces.msg import Waypoint

from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.ros_session import RosSession

FOOTPRINT_RADIUS_M = 0.15


class FleetClient(RosSession):
    def __init__(self, domain_id: int, robots: list[str]):
        super().__init__('test_fleet_client', domain_id, spin_period_s=0.02)
        self.robots = list(robots)
        self.client = self.action_client(FleetMove, '/fleet/move')
        self.truth: dict[str, object] = {}
        self.truth_count: dict[str, int] = {}        # ground truth messages received per robot
        self.min_gap_m = math.inf
        self.min_gap_pair: tuple[str, str] | None = None
        self.min_gaps: dict[frozenset, float] = {}     # per pair of robots, since reset_gap()
        self.feedback: list[tuple[float, object]] = []
        self.on_feedback = None       # called with (receive time, feedback) as each one arrives
        for name in robots:
            self.node.create_subscription(Odometry, f'/{name}/ground_truth',
                                          lambda m, n=name: self._on_truth(n, m), 20)

    def _on_truth(self, name: str, msg: Odometry) -> None:
        pose = odometry_to_pose(msg)
        self.truth[name] = pose
        self.truth_count[name] = self.truth_count.get(name, 0) + 1
        for other, p in self.truth.items():
            if other != name:
                d = math.hypot(pose.x - p.x, pose.y - p.y)
                key = frozenset((name, other))
                self.min_gaps[key] = min(d, self.min_gaps.get(key, math.inf))
                if d < self.min_gap_m:
                    self.min_gap_m = d
                    self.min_gap_pair = (name, other)

    def fresh_truth(self, timeout_s: float = 10.0, messages: int = 40,
                    robots: list[str] | None = None) -> dict[str, object]:
        """Every robot's ground truth as published after this call: what a result is judged on.
        The last one received may be older than the result when this process was starved, its
        messages waiting in the queue (depth 20); ``messages`` more than that, received after the
        call (0.8 s at the bridge's 50 Hz), include one published after it. The bridge's stamps are
        on its plant clock, which a stalled bridge puts behind the system clock: no use here.
        ``robots``: wait for these only (one whose link is dark sends none); the others' last."""
        start = dict(self.truth_count)
        wanted = self.robots if robots is None else robots
        self.spin_while_not(lambda: all(self.truth_count.get(n, 0) - start.get(n, 0) >= messages
                                        for n in wanted),
                            timeout_s, f'{messages} ground truth messages of every robot')
        return dict(self.truth)

    def reset_gap(self) -> None:
        self.min_gap_m = math.inf
        self.min_gap_pair = None
        self.min_gaps.clear()

    def min_gap_between(self, a: str, b: str) -> float:
        """The closest the true centres of ``a`` and ``b`` came since reset_gap() [m]."""
        return self.min_gaps.get(frozenset((a, b)), math.inf)

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """The fleet seen over DDS: every action server this client (or a subclass) made, each robot's
        ground truth, the rejection topic; then 1 s more for the rest of discovery."""
        self.wait_for_servers(timeout_s)
        self.spin_while_not(lambda: self.client.server_is_ready()
                            and len(self.truth) == len(self.robots)
                            and self.node.count_publishers('/fleet/move/rejections') > 0,
                            timeout_s,
                            lambda: f'fleet not ready over DDS (truth from {sorted(self.truth)})')
        self.spin_for(1.0)

    @staticmethod
    def goal(robots, points, **fields) -> FleetMove.Goal:
        g = FleetMove.Goal()
        g.robots = list(robots)
        g.goals = [Waypoint(x=float(x), y=float(y), theta=float(t)) for x, y, t in points]
        for k, v in fields.items():
            setattr(g, k, v)
        return g

    def send(self, goal, timeout_s: float = 20.0):
        future = self.client.send_goal_async(goal, feedback_callback=self._on_feedback)
        return self.goal_response(future, timeout_s)

    def _on_feedback(self, message) -> None:
        now = time.monotonic()
        self.feedback.append((now, message.feedback))
        if self.on_feedback is not None:
            self.on_feedback(now, message.feedback)

    def result(self, handle, timeout_s: float):
        return self.goal_result(handle, timeout_s)

