"""Jumps in a robot's ground truth, judged on the simulator's own stamps (no rclpy).

A simulated world that did not survive a simulator restart shows as a jump: the restarted simulator
puts the robots somewhere they were not. A judge that listens to the ground truth on a loaded
machine may also miss samples (its reliable writer keeps only its last 10: 0.2 s at 50 Hz), and a
gap must not look like a jump. ``TruthSteps`` is fed each message as it arrives, with the stamp the
simulator gave it and the publisher (DDS writer) it came from, and tells the two apart:

* from one writer (one simulator process), a step is a jump if it is longer than the robot can drive
  in the time between the two stamps (``speed_m_s``, the plant's top speed: full duty in the
  kiwi drive's fastest direction) plus ``margin_m``. The stamps are the world's clock (the time a
  plant instant is simulated at), so a simulator that stalled spreads no motion over the stall, and
  samples the judge missed widen the allowance by exactly the time they covered;
* from a new writer (a restarted simulator), a step is a jump if it is longer than ``resume_m``:
  the world is gone while no simulator runs, so the stamps' gap (the restart) allows no motion, and
  a restarted simulator resumes the robots where the state file has them (at most 0.1 s of motion
  before the old one died, 2 cm at 0.2 m/s). If the judge missed the old writer's last samples,
  the motion they covered is unknown: a test that kills the simulator says when
  (:meth:`TruthSteps.killed_at`), and the allowance grows by the top speed times the time from the
  last sample heard to the kill (nothing when the judge heard the world up to its end).

``jumps`` lists each jump found since the last ``reset`` (a line each); ``max_step_m`` and
``where`` the longest step, whatever it allowed, for the test's printout.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Hashable

from omnifleet_core.robot import DEFAULT_ROBOT

#: The plant's top speed [m/s]: every wheel at its no-load speed, along the direction perpendicular
#: to one wheel's drive axis (the other two carry the motion at cos 30 degrees): 0.39 m/s.
TOP_SPEED_M_S = (DEFAULT_ROBOT.no_load_speed_rad_s * DEFAULT_ROBOT.wheel_radius_m
                 / math.cos(math.pi / 6))


@dataclass(frozen=True)
class _Sample:
    writer: Hashable
    stamp_s: float
    x: float
    y: float


class TruthSteps:
    """The jumps in each robot's ground truth, fed message by message (module docstring)."""

    def __init__(self, speed_m_s: float = TOP_SPEED_M_S, margin_m: float = 0.08,
                 resume_m: float = 0.08):
        for name, value in (('speed_m_s', speed_m_s), ('margin_m', margin_m),
                            ('resume_m', resume_m)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name}: must be a finite number >= 0, got {value!r}')
        self.speed_m_s = float(speed_m_s)
        self.margin_m = float(margin_m)
        self.resume_m = float(resume_m)
        self.last: dict[str, _Sample] = {}
        self.killed_s = -math.inf
        self.reset()

    def killed_at(self, stamp_s: float) -> None:
        """The simulator was killed at ``stamp_s`` [s, the stamps' clock: ROS time] or before."""
        self.killed_s = float(stamp_s)

    def reset(self) -> None:
        """Forget the jumps and the longest step found so far (not the robots' last samples)."""
        self.jumps: list[str] = []
        self.max_step_m = 0.0
        self.where: tuple | None = None

    def _allowed_m(self, before: _Sample, after: _Sample) -> float:
        """The longest step from ``before`` to ``after`` that is no jump [m]."""
        if after.writer != before.writer:
            return self.resume_m + self.speed_m_s * max(0.0, self.killed_s - before.stamp_s)
        return self.speed_m_s * max(0.0, after.stamp_s - before.stamp_s) + self.margin_m

    def add(self, robot: str, writer: Hashable, stamp_s: float, x: float, y: float) -> None:
        """Robot ``robot``'s ground truth (x, y) [m, map frame] stamped ``stamp_s`` [s], published
        by ``writer`` (anything that tells two simulator processes apart: a DDS publisher gid)."""
        sample = _Sample(writer, float(stamp_s), float(x), float(y))
        before = self.last.get(robot)
        self.last[robot] = sample
        if before is None:
            return
        step = math.hypot(sample.x - before.x, sample.y - before.y)
        if step > self.max_step_m:
            self.max_step_m, self.where = step, (robot, (before.x, before.y), (sample.x, sample.y))
        allowed = self._allowed_m(before, sample)
        if step > allowed:
            how = ('a restarted simulator' if sample.writer != before.writer else
                   f'{sample.stamp_s - before.stamp_s:.3f} s apart on the stamps')
            self.jumps.append(f'{robot} jumped {step:.3f} m (allowed {allowed:.3f} m, {how}) '
                              f'from ({before.x:.3f}, {before.y:.3f}) '
                              f'to ({sample.x:.3f}, {sample.y:.3f})')
