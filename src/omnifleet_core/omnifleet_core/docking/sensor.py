"""The simulated short-range relative-pose sensor: an IR / time-of-flight beacon pair.

robot_a carries the beacon, robot_b the reader. At fixed sample times k / rate_hz (20 Hz) the reader
reports robot_b's pose in robot_a's body frame, when the gap between the two footprints (centre
distance minus the contact distance) is at most ``range_m`` (0.5 m) and the headings differ by at
most ``max_heading_rad`` (the beacon's field of view). Each reading carries Gaussian noise of
``position_sigma_m`` (1 mm) on x and y and ``heading_sigma_rad`` (0.2 deg) on the heading.

Every sample time draws the same random numbers whether or not the peer is in range, from a stream
of its own seeded by ``seed``, so a seed gives the same noise however the simulation is stepped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


@dataclass(frozen=True)
class RelativePoseReading:
    """One reading: robot_b's pose in robot_a's frame [m, rad] at sample time t_s [s]."""

    t_s: float
    pose: Pose2D


@dataclass(frozen=True)
class RelativePoseSensorConfig:
    rate_hz: float = 20.0
    range_m: float = 0.5
    position_sigma_m: float = 0.001
    heading_sigma_rad: float = math.radians(0.2)
    max_heading_rad: float = math.radians(30.0)

    def __post_init__(self) -> None:
        for name in ('rate_hz', 'range_m', 'max_heading_rad'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'RelativePoseSensorConfig.{name} must be > 0, got {value!r}')
        for name in ('position_sigma_m', 'heading_sigma_rad'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'RelativePoseSensorConfig.{name} must be >= 0, got {value!r}')


class RelativePoseSensor:
    """Samples the true relative pose of two robots (simulation: it reads ground truth)."""

    def __init__(self, seed: int = 0, config: RelativePoseSensorConfig = RelativePoseSensorConfig(),
                 params: RobotParams = DEFAULT_ROBOT, start_time_s: float = 0.0):
        self.config = config
        self.params = params
        self.rng = np.random.default_rng([seed, 0xD0C])
        self.period_s = 1.0 / config.rate_hz
        # Index of the next sample time (k * period).
        self._next_k = int(math.floor(start_time_s / self.period_s + 1e-9)) + 1

    def in_range(self, relative_b_in_a: Pose2D) -> bool:
        gap = math.hypot(relative_b_in_a.x, relative_b_in_a.y) - 2.0 * self.params.footprint_radius_m
        return gap <= self.config.range_m and abs(relative_b_in_a.theta) <= self.config.max_heading_rad

    def poll(self, t_s: float, pose_a: Pose2D, pose_b: Pose2D) -> list[RelativePoseReading]:
        """Readings for every sample time up to ``t_s`` [s] since the last call, taken at the given
        true poses (map frame); empty when none fell due or the peer was out of range."""
        out = []
        c = self.config
        while self._next_k * self.period_s <= t_s + 1e-9:
            t = self._next_k * self.period_s
            self._next_k += 1
            noise = self.rng.normal(0.0, 1.0, 3)
            rel = pose_b.relative_to(pose_a)
            if not self.in_range(rel):
                continue
            out.append(RelativePoseReading(t, Pose2D(
                rel.x + c.position_sigma_m * noise[0], rel.y + c.position_sigma_m * noise[1],
                wrap_angle(rel.theta + c.heading_sigma_rad * noise[2]))))
        return out
