"""Is a robot still responding? A pure monitor fed with the times [s, monotonic] of what it heard.

A robot is unresponsive when no pose arrived for longer than ``timeout_s``, or while one of its
navigate goals runs, no feedback arrived and it did not move (its navigate server, the one commander
while the fleet moves it, is then not driving it) for longer than ``timeout_s``. It is responsive again once
poses have been fresh for ``recovery_s`` and its action server is visible; a robot never heard from
before is responsive with its first pose (the hysteresis is for robots that fell silent, not for
start-up).

A navigate goal that is not answered yet says nothing here: over a lossy link a goal's request or
answer lost in a burst is repaired only at the writer's next heartbeat (Fast DDS: every 3 s; answers
came 3-12 s late under 20 % loss in bursts), while the pose stream, 50 samples a second, goes on.
The mission re-sends such a goal after its own answer timeout
(:class:`omnifleet_core.fleet.execution.ExecutionParams`); a robot whose poses stop is caught by the
pose verdict above. The feedback stream stalls the same way (silences of 1.2 s and more, every
few seconds, on a robot that drove on): a robot that moves is not judged on its feedback, and after
a feedback silence that the poses outlived (the verdict cleared while they stayed fresh), feedback
is judged again only once it flows again, so that a stalled stream does not make the robot flap
between the two verdicts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

DEFAULT_TIMEOUT_S = 1.5
MOVED_M = 0.01          # a pose this far from the last one counted as motion [m] ...
MOVED_RAD = 0.02        # ... or turned this far [rad]
NEVER_HEARD = 'no pose received yet'
NO_SERVER = 'its navigate_waypoints server is not visible'
NO_FEEDBACK = 'no navigate feedback'


@dataclass
class Liveness:
    """The last times [s] a robot was heard from, and the verdict."""

    timeout_s: float = DEFAULT_TIMEOUT_S
    recovery_s: float = 1.0
    last_pose_s: float = -math.inf
    first_fresh_pose_s: float = -math.inf
    goal_active: bool = False
    last_feedback_s: float = -math.inf
    feedback_watch: bool = True   # judge feedback silences (off after one the poses outlived)
    last_motion_s: float = -math.inf
    moved_from: tuple = ()        # (x [m], y [m], theta [rad]) where it last counted as moving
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

    def on_position(self, now_s: float, x: float, y: float, theta: float) -> None:
        """The robot's pose (map frame) as the supervision reads it (not every message)."""
        if self.moved_from:
            x0, y0, t0 = self.moved_from
            turned = abs(math.remainder(theta - t0, math.tau))
            if math.hypot(x - x0, y - y0) < MOVED_M and turned < MOVED_RAD:
                return
        self.moved_from = (x, y, theta)
        self.last_motion_s = now_s

    def on_goal_answered(self, accepted: bool, now_s: float) -> None:
        self.goal_active = accepted
        self.last_feedback_s = now_s

    def on_feedback(self, now_s: float) -> None:
        self.last_feedback_s = now_s
        self.feedback_watch = True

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
        elif (not self.unresponsive_reason and self.goal_active and self.feedback_watch
                and now_s - self.last_feedback_s > self.timeout_s
                and now_s - self.last_motion_s > self.timeout_s):
            reason = f'{NO_FEEDBACK} for {now_s - self.last_feedback_s:.1f} s'
        if reason:
            self.unresponsive_reason = reason
        elif self.unresponsive_reason:
            # Back only once the pose has been fresh for a while (at start-up: at once) and the
            # server is visible.
            settled = not self.ever_responsive or now_s - self.first_fresh_pose_s >= self.recovery_s
            if settled and not self.server_ready:
                self.unresponsive_reason = NO_SERVER
            elif settled:
                if self.unresponsive_reason.startswith(NO_FEEDBACK):
                    self.feedback_watch = False
                self.unresponsive_reason = ''
                self.goal_active = False
        if not self.unresponsive_reason:
            self.ever_responsive = True
        return self.unresponsive_reason
