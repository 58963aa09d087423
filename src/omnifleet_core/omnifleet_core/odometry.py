"""Wheel odometry from cumulative quadrature encoder counts.

Counts are differenced with 16-bit wrap (the STM32's timer counters are 16 bits wide), converted to
wheel angles (3960 counts per revolution), mapped to a body displacement by the forward kinematics,
and integrated as an exact arc at constant twist over each update.

A re-seed (``WheelOdometry.reseed``; ``check_odometry_seed`` says whether one may be taken) sets the
pose the integration goes on from, e.g. where a docked pair's estimate puts a member at its undock
(the member's own wheels slip against the latch while it is carried, docs/commanders.md): the counts
baseline is kept, so no motion is lost or invented by it.
"""
from __future__ import annotations

import math
from typing import Sequence

from omnifleet_core.geometry import Pose2D, integrate_body_displacement
from omnifleet_core.kinematics import forward_kinematics
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams

COUNTER_MODULUS = 1 << 16
#: The farthest a re-seed may move the odometry [m]: it corrects the drift of a carry (12 cm over a
#: 9 m carry of the 20-robot shift, docs/commanders.md), it does not place a robot elsewhere.
MAX_SEED_JUMP_M = 1.0
#: A re-seed's orientation must be a unit quaternion about z within this (norm error, and the x, y
#: components: about twice the roll or pitch [rad]).
SEED_QUATERNION_TOLERANCE = 0.01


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


def check_odometry_seed(position: Sequence[float], quaternion: Sequence[float], frame_id: str,
                        odom_frame: str, current: Pose2D | None) -> str | None:
    """Why a re-seed of the odometry at ``position`` (x, y [m]) with orientation ``quaternion``
    (x, y, z, w), given in frame ``frame_id``, cannot be taken by the odometry of frame
    ``odom_frame`` now at ``current`` (None: no odometry yet); None when it can."""
    values = [float(v) for v in (*position, *quaternion)]
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        return f'not a finite pose: position {tuple(position)}, orientation {tuple(quaternion)}'
    if frame_id != odom_frame:
        return (f'frame {frame_id!r} is not this odometry\'s frame {odom_frame!r} (a re-seed is '
                f'given in the odometry\'s own frame)')
    x, y, qx, qy, qz, qw = values
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > SEED_QUATERNION_TOLERANCE:
        return f'orientation: not a unit quaternion (norm {norm:.4g})'
    if math.hypot(qx, qy) > SEED_QUATERNION_TOLERANCE:
        return f'orientation: not a rotation about z (x {qx:.4g}, y {qy:.4g})'
    if current is None:
        return 'no odometry yet to re-seed'
    jump = math.hypot(x - current.x, y - current.y)
    if jump > MAX_SEED_JUMP_M:
        return (f'({x:.4g}, {y:.4g}) is {jump:.4g} m from the odometry\'s ({current.x:.3f}, '
                f'{current.y:.3f}): a re-seed corrects drift (at most {MAX_SEED_JUMP_M} m), it does '
                f'not move the robot')
    return None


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

    def reseed(self, pose: Pose2D) -> Pose2D:
        """Go on from ``pose`` (module docstring): the counts baseline, the twist and the distance
        are kept. Returns the pose it replaced."""
        before, self.pose = self.pose, pose
        return before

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
