"""Is a robot still responding? A pure monitor fed with the times [s, monotonic] of what it heard.

A robot is unresponsive when no pose arrived for longer than ``timeout_s``, or while one of its
navigate goals runs, no feedback arrived for longer than ``timeout_s``. It is responsive again once
poses have been fresh for ``recovery_s`` and its action server is visible; a robot never heard from
before is responsive with its first pose (the hysteresis is for robots that fell silent, not for
start-up).

A navigate goal that is not answered yet says nothing here: over a lossy link a goal's request or
answer lost in a burst is repaired only at the writer's next heartbeat (Fast DDS: every 3 s), while
the pose stream, 50 samples a second, goes on. The mission re-sends such a goal after its own answer
timeout (:class:`omnifleet_core.fleet.execution.ExecutionParams`); a robot whose poses stop is
caught by the pose verdict above.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

DEFAULT_TIMEOUT_S = 1.5
NEVER_HEARD = 'no pose received yet'
NO_SERVER = 'its navigate_waypoints server is not visible'


@dataclass
class Liveness:
    """The last times [s] a robot was heard from, and the verdict."""

    timeout_s: float = DEFAULT_TIMEOUT_S
    recovery_s: float = 1.0
    last_pose_s: float = -math.inf
    first_fresh_pose_s: float = -math.inf
    goal_active: bool = False
    last_feedback_s: float = -math.inf
    server_ready: bool = True
    unresponsive_reason: str = ''
    ever_responsive: bool = False

    def __post_init__(self) -> None:
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise ValueError(f'timeout_s: must be > 0 s, got {self.timeout_s}')

    def on_pose(self, now_s: float) -> None:
        if now_s - self.last_pose_s > self.timeout_s:
            self.first_fresh_pose_s = now_s
        self.last_pose_s = now_s

    def on_goal_answered(self, accepted: bool, now_s: float) -> None:
        self.goal_active = accepted
        self.last_feedback_s = now_s

    def on_feedback(self, now_s: float) -> None:
        self.last_feedback_s = now_s

    def on_goal_ended(self) -> None:
        self.goal_active = False

    @property
    def responsive(self) -> bool:
        return not self.unresponsive_reason

    def check(self, now_s: float) -> str:
        """Update and return the verdict: '' when responsive, else why not (with the ages [s])."""
        reason = ''
        pose_age = now_s - self.last_pose_s
        if pose_age > self.timeout_s:
            reason = (NEVER_HEARD if math.isinf(pose_age)
                      else f'no pose for {pose_age:.1f} s')
        elif (not self.unresponsive_reason and self.goal_active
                and now_s - self.last_feedback_s > self.timeout_s):
            reason = f'no navigate feedback for {now_s - self.last_feedback_s:.1f} s'
        if reason:
            self.unresponsive_reason = reason
        elif self.unresponsive_reason:
            # Back only once the pose has been fresh for a while (at start-up: at once) and the
            # server is visible.
            settled = not self.ever_responsive or now_s - self.first_fresh_pose_s >= self.recovery_s
            if settled and not self.server_ready:
                self.unresponsive_reason = NO_SERVER
            elif settled:
                self.unresponsive_reason = ''
                self.goal_active = False
        if not self.unresponsive_reason:
            self.ever_responsive = True
        return self.unresponsive_reason
