"""A blocking mission client over ROS 2 for scripts and the demo (in the spirit of Nav2's simple
commander, with snake_case names): send goals to robots and the fleet, wait with timeouts, log events.

Every goal sent is recorded as an event (robot, action, start/end wall time in ns, goal summary,
outcome) so that ``omnifleet report`` can cut the recorded bag into runs.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import NavigateWaypoints
from omnifleet_interfaces.msg import Waypoint
from rclpy.action import ActionClient

from omnifleet_core.geometry import Pose2D
from omnifleet_ros.msg_yaml import message_to_data
from omnifleet_ros.ros_session import RosSession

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


class MissionClient(RosSession):
    def __init__(self, log=print):
        super().__init__('omnifleet_mission', handle_signals=False)
        self.clients: dict[tuple[str, str], ActionClient] = {}
        self.events: list[Event] = []
        self.log = log

    def _client(self, action_type, name: str) -> ActionClient:
        key = (action_type.__name__, name)
        if key not in self.clients:
            self.clients[key] = self.action_client(action_type, name)
            self.spin_for(0.5)      # let the rejections subscription match before the first goal
        return self.clients[key]

    def run_goal(self, action_type, name: str, goal, robot: str, kind: str, timeout_s: float,
                 on_feedback=None) -> Event:
        """Send a goal and wait for its result; returns the recorded event."""
        client = self._client(action_type, name)
        if not client.wait_for_server(timeout_sec=20.0):
            raise RuntimeError(f'{name}: action server not available')
        event = Event(kind, robot, time.time_ns(), goal=message_to_data(goal))
        self.events.append(event)
        handle = self.spin_until(client.send_goal_async(goal, feedback_callback=on_feedback),
                                 20.0, f'{name} goal')
        if not handle.accepted:
            try:
                reason = self.rejection_reason(goal, 2.0)
            except TimeoutError:
                reason = 'no reason published'
            event.outcome, event.end_ns = 'rejected', time.time_ns()
            event.result = {'error_msg': reason}
            return event
        try:
            response = self.spin_until(handle.get_result_async(), timeout_s, f'{name} result')
        except TimeoutError:
            self.spin_until(handle.cancel_goal_async(), 10.0, f'{name} cancel')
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
