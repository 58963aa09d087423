"""A blocking mission client over ROS 2 for scripts and the demo (in the spirit of Nav2's simple
commander, with snake_case names): send goals to robots and the fleet, wait with timeouts, log events.

Every goal sent is recorded as an event (robot, action, start/end wall time in ns, goal summary,
outcome) so that ``omnifleet report`` can cut the recorded bag into runs.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import rclpy
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import NavigateWaypoints
from omnifleet_interfaces.msg import Waypoint
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from omnifleet_core.geometry import Pose2D
from omnifleet_ros.msg_yaml import goal_fingerprint, message_to_data

STATUS = {GoalStatus.STATUS_SUCCEEDED: 'succeeded', GoalStatus.STATUS_ABORTED: 'aborted',
          GoalStatus.STATUS_CANCELED: 'canceled'}


@dataclass
class Event:
    kind: str
    robot: str
    start_ns: int
    end_ns: int = 0
    goal: dict = field(default_factory=dict)
    outcome: str = ''
    result: dict = field(default_factory=dict)


class MissionClient:
    def __init__(self, log=print):
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('omnifleet_mission', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients: dict[tuple[str, str], ActionClient] = {}
        self.events: list[Event] = []
        self._rejection_subs: dict = {}
        self._rejections: list[tuple[str, str, str]] = []
        self.log = log

    def _client(self, action_type, name: str) -> ActionClient:
        key = (action_type.__name__, name)
        if key not in self.clients:
            self.clients[key] = ActionClient(self.node, action_type, name)
        return self.clients[key]

    def _spin_until(self, future, timeout_s: float, what: str):
        end = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > end:
                raise TimeoutError(f'{what}: no answer within {timeout_s:.0f} s')
            self.executor.spin_once(timeout_sec=0.05)
        return future.result()

    def _spin_until_time(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def run_goal(self, action_type, name: str, goal, robot: str, kind: str, timeout_s: float,
                 on_feedback=None) -> Event:
        """Send a goal and wait for its result; returns the recorded event."""
        client = self._client(action_type, name)
        if not client.wait_for_server(timeout_sec=20.0):
            raise RuntimeError(f'{name}: action server not available')
        digest = goal_fingerprint(goal)
        reasons: list[str] = []
        if name not in self._rejection_subs:
            from omnifleet_interfaces.msg import GoalRejection
            self._rejection_subs[name] = (self.node.create_subscription(
                GoalRejection, f'{name}/rejections', lambda m, n=name: self._rejections.append(
                    (n, m.goal_sha256, m.reason)), 10))
            self._spin_until_time(0.5)
        event = Event(kind, robot, time.time_ns(), goal=message_to_data(goal))
        self.events.append(event)
        handle = self._spin_until(client.send_goal_async(goal, feedback_callback=on_feedback),
                                  20.0, f'{name} goal')
        if not handle.accepted:
            end = time.monotonic() + 2.0
            while time.monotonic() < end and not reasons:
                reasons = [r for n, d, r in self._rejections if n == name and d == digest]
                self.executor.spin_once(timeout_sec=0.05)
            event.outcome, event.end_ns = 'rejected', time.time_ns()
            event.result = {'error_msg': reasons[0] if reasons else 'no reason published'}
            return event
        try:
            response = self._spin_until(handle.get_result_async(), timeout_s, f'{name} result')
        except TimeoutError:
            self._spin_until(handle.cancel_goal_async(), 10.0, f'{name} cancel')
            event.outcome, event.end_ns = 'timeout', time.time_ns()
            return event
        event.end_ns = time.time_ns()
        event.outcome = STATUS.get(response.status, str(response.status))
        event.result = message_to_data(response.result)
        return event

    def navigate(self, robot: str, waypoints: list[Pose2D], controller: str = '',
                 max_speed_mps: float = 0.2, timeout_s: float = 300.0) -> Event:
        goal = NavigateWaypoints.Goal()
        goal.waypoints = [Waypoint(x=float(p.x), y=float(p.y), theta=float(p.theta)) for p in waypoints]
        goal.controller = controller
        goal.max_speed_mps = max_speed_mps
        return self.run_goal(NavigateWaypoints, f'/{robot}/navigate_waypoints', goal, robot,
                             'navigate', timeout_s)

    def close(self) -> None:
        for client in self.clients.values():
            client.destroy()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _waypoints(poses: list[Pose2D]) -> list[Waypoint]:
    return [Waypoint(x=float(p.x), y=float(p.y), theta=float(p.theta)) for p in poses]


class FleetMissionClient(MissionClient):
    """MissionClient with the fleet's actions: /fleet/move, /fleet/dock, /fleet/undock."""

    def fleet_move(self, goals: dict[str, Pose2D], timeout_s: float = 300.0,
                   on_feedback=None) -> Event:
        from omnifleet_interfaces.action import FleetMove
        goal = FleetMove.Goal()
        goal.robots = list(goals)
        goal.goals = _waypoints(list(goals.values()))
        return self.run_goal(FleetMove, '/fleet/move', goal, ','.join(goals), 'fleet_move',
                             timeout_s, on_feedback)

    def dock(self, robot_a: str, robot_b: str, lateral: bool, timeout_s: float = 240.0,
             on_feedback=None) -> Event:
        from omnifleet_interfaces.action import Dock
        goal = Dock.Goal(robot_a=robot_a, robot_b=robot_b,
                         mode=Dock.Goal.MODE_LATERAL if lateral else Dock.Goal.MODE_LONGITUDINAL)
        return self.run_goal(Dock, '/fleet/dock', goal, f'{robot_a},{robot_b}', 'dock', timeout_s,
                             on_feedback)

    def undock(self, coupled_name: str, timeout_s: float = 120.0) -> Event:
        from omnifleet_interfaces.action import Undock
        goal = Undock.Goal(coupled_name=coupled_name)
        return self.run_goal(Undock, '/fleet/undock', goal, coupled_name, 'undock', timeout_s)
