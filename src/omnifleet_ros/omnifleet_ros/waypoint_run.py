"""One running navigate_waypoints goal: its controller, timing and tracking figures.

Shared by the robots' navigate server and the dock coordinator's server for a latched pair, which
serve the same action: both step the controller at their control rate, report the same feedback
and fill the same result figures.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from omnifleet_interfaces.action import NavigateWaypoints
from rclpy.task import Future

from omnifleet_core.control.base import describe_miss, goal_time_limit_s
from omnifleet_core.geometry import Pose2D
from omnifleet_core.paths import path_length_m
from omnifleet_core.sampling import RateDivider
from omnifleet_ros.conversions import pose_to_waypoint

# Feedback of a running goal [Hz]: its followers (the fleet planner's liveness, 1.2 s without it;
# a user's send_goal --feedback) need a few a second, and each message is a DDS delivery to every
# action client: at the control rate (20 Hz) a 100-robot fleet sent the fleet planner 2000 a second.
FEEDBACK_RATE_HZ = 10.0


@dataclass
class WaypointRun:
    goal_handle: object
    controller: object          # a started omnifleet_core controller
    future: Future              # set to the Result when the run ends
    started: float              # time.monotonic() at the start [s]
    timeout_s: float
    last_tick: float
    samples: int = 0
    max_dev: float = 0.0        # largest |cross-track error| seen [m]
    sum_sq: float = 0.0         # sum of squared cross-track errors [m^2]
    max_dt: float = 0.0         # longest control period seen [s]
    holds: int = 0              # control ticks the robot was held on an old pose
    max_delay: float = 0.0      # longest loop round trip the controller was told of [s]
    min_delay_scale: float = 1.0  # the controller's lowest speed/gain factor for it (if it has one)
    finished: bool = False

    final: Pose2D | None = None  # the goal's last waypoint
    feedback_rate: RateDivider = field(default_factory=lambda: RateDivider(FEEDBACK_RATE_HZ))

    @classmethod
    def start(cls, goal_handle, controller, goal, pose: Pose2D, waypoints: list[Pose2D],
              feedback_rate_hz: float = FEEDBACK_RATE_HZ) -> tuple['WaypointRun', float]:
        """Start ``controller`` on ``goal`` from ``pose``; returns the run and the path length [m].
        The run times out after ``goal_time_limit_s`` of the path (three times it at the goal's
        speed, the turns, 20 s, after the last earliest arrival); its feedback is due
        ``feedback_rate_hz`` times a second (:meth:`feedback_due`)."""
        controller.start(waypoints, pose, goal.max_speed_mps, goal.position_tolerance_m,
                         goal.heading_tolerance_rad, list(goal.earliest_arrival_s) or None)
        path = [pose] + waypoints
        limit = goal_time_limit_s(path, goal.max_speed_mps, goal.earliest_arrival_s)
        now = time.monotonic()
        return (cls(goal_handle, controller, Future(), now, limit, now, final=waypoints[-1],
                    feedback_rate=RateDivider(feedback_rate_hz)),
                path_length_m(path))

    def feedback_due(self, now: float) -> bool:
        """Whether the tick at monotonic time ``now`` [s] sends feedback: the first tick does, then
        about ``feedback_rate_hz`` a second."""
        return self.feedback_rate.due(now)

    def timed_out(self, now: float, pose: Pose2D) -> str:
        """'' while within the time limit; else the timeout's message (how far ``pose`` is)."""
        if now - self.started <= self.timeout_s:
            return ''
        return f'not arrived after {self.timeout_s:.0f} s ({describe_miss(pose, self.final)})'

    def step(self, pose: Pose2D, now: float, loop_delay_s: float = 0.0):
        """One control period at monotonic time ``now``: (command, status) of the controller,
        told the loop's round trip ``loop_delay_s`` [s] (control.delay), with the period, the
        delay and the cross-track error recorded."""
        dt = now - self.last_tick
        self.last_tick = now
        self.max_dt = max(self.max_dt, dt)
        self.controller.loop_delay_s = loop_delay_s
        self.max_delay = max(self.max_delay, loop_delay_s)
        command, status = self.controller.update(pose, now - self.started, dt)
        self.min_delay_scale = min(self.min_delay_scale, getattr(self.controller, 'delay_scale', 1.0))
        self.samples += 1
        self.max_dev = max(self.max_dev, abs(status.cross_track_error_m))
        self.sum_sq += status.cross_track_error_m ** 2
        return command, status

    @staticmethod
    def feedback(pose: Pose2D, status) -> NavigateWaypoints.Feedback:
        fb = NavigateWaypoints.Feedback()
        fb.current_pose = pose_to_waypoint(pose)
        fb.current_waypoint_index = status.target_index
        fb.cross_track_error_m = status.cross_track_error_m
        fb.distance_remaining_m = status.distance_remaining_m
        return fb

    def result(self, code: int, message: str, final_pose: Pose2D | None) -> NavigateWaypoints.Result:
        """Mark the run finished and build its result (figures over the whole run)."""
        self.finished = True
        result = NavigateWaypoints.Result()
        result.error_code = code
        result.error_msg = message
        if final_pose is not None:
            result.final_pose = pose_to_waypoint(final_pose)
        result.max_deviation_m = self.max_dev
        result.rmse_m = math.sqrt(self.sum_sq / self.samples) if self.samples else 0.0
        result.duration_s = time.monotonic() - self.started
        return result

    def end(self, transition: str, result) -> None:
        """Move the goal to its terminal state (``succeed``/``abort``/``canceled``), answer it."""
        if self.goal_handle.is_active:
            getattr(self.goal_handle, transition)()
        if not self.future.done():
            self.future.set_result(result)
