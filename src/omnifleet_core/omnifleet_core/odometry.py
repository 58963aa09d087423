"""Wheel odometry from cumulative quadrature encoder counts.

Counts are differenced with 16-bit wrap (the STM32's timer counters are 16 bits wide), converted to
wheel angles (3960 counts per revolution), mapped to a body displacement by the forward kinematics,
and integrated as an exact arc at constant twist over each update.
"""
from __future__ import annotations

import math
from typing import Sequence

from omnifleet_core.geometry import Pose2D, integrate_body_displacement
from omnifleet_core.kinematics import forward_kinematics
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams

COUNTER_MODULUS = 1 << 16


def wrap_count_delta(current: float, previous: float, modulus: int = COUNTER_MODULUS) -> float:
    """The signed difference current - previous of a counter that wraps at ``modulus``.

    Valid while the true change is smaller than half the modulus (32768 counts: 8 wheel revolutions).
    """
    half = modulus // 2
    return (current - previous + half) % modulus - half


def encoder_variances(distance_m: float) -> tuple[float, float]:
    """(x and y position variance [m^2], yaw variance [rad^2]) of encoder-only odometry after
    ``distance_m`` of travel: its drift is about 1 % of the distance in position and 3 deg per metre
    in heading, on top of 1 mm and 1 mrad."""
    d = max(0.0, float(distance_m))
    return (1e-3 + 0.01 * d) ** 2, (1e-3 + 0.05 * d) ** 2


class WheelOdometry:
    """Integrates the pose of the robot (odom frame) from its three encoder counters."""

    def __init__(self, params: RobotParams = DEFAULT_ROBOT, initial_pose: Pose2D = Pose2D()):
        self.params = params
        self.pose = initial_pose
        self._last_counts: tuple[float, float, float] | None = None
        self.twist = (0.0, 0.0, 0.0)
        self.distance_m = 0.0

    def reset(self, pose: Pose2D, counts: Sequence[float] | None = None) -> None:
        """Set the pose; the next update re-baselines on its counts unless ``counts`` are given."""
        self.pose = pose
        self._last_counts = None if counts is None else tuple(float(c) for c in counts)
        self.twist = (0.0, 0.0, 0.0)

    def update(self, counts: Sequence[float], dt_s: float | None = None) -> Pose2D:
        """Advance with new cumulative counts (ints from hardware; floats in the ideal simulator).

        ``dt_s`` [s] is the time since the previous counts, used only for the twist estimate.
        The first call only takes the baseline.
        """
        counts = tuple(map(float, counts))
        if len(counts) != 3:
            raise ValueError(f'expected 3 encoder counts, got {len(counts)}')
        if self._last_counts is None:
            self._last_counts = counts
            return self.pose
        rad_per_count = 2.0 * math.pi / self.params.counts_per_rev
        half = COUNTER_MODULUS // 2         # wrap_count_delta, inline: this runs per robot per tick
        dphi = [((c - p + half) % COUNTER_MODULUS - half) * rad_per_count
                for c, p in zip(counts, self._last_counts)]
        self._last_counts = counts
        dx, dy, dth = forward_kinematics(dphi, self.params)
        self.pose = integrate_body_displacement(self.pose, dx, dy, dth)
        self.distance_m += math.hypot(dx, dy)
        if dt_s and dt_s > 0:
            self.twist = (dx / dt_s, dy / dt_s, dth / dt_s)
        return self.pose
