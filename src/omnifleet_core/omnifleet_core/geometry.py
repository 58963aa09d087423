"""Planar poses and angle helpers (REP-103: x forward, y left, yaw counter-clockwise, radians)."""
from __future__ import annotations

import math
from dataclasses import dataclass


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position [m] and heading theta [rad] in some frame (map or odom)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def compose(self, other: 'Pose2D') -> 'Pose2D':
        """This pose followed by ``other`` expressed in this pose's frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(self.x + c * other.x - s * other.y,
                      self.y + s * other.x + c * other.y,
                      wrap_angle(self.theta + other.theta))

    def relative_to(self, origin: 'Pose2D') -> 'Pose2D':
        """This pose expressed in the frame of ``origin`` (the inverse of compose)."""
        dx, dy = self.x - origin.x, self.y - origin.y
        c, s = math.cos(origin.theta), math.sin(origin.theta)
        return Pose2D(c * dx + s * dy, -s * dx + c * dy, wrap_angle(self.theta - origin.theta))

    def distance_to(self, other: 'Pose2D') -> float:
        """Euclidean distance between the two positions [m]."""
        return math.hypot(other.x - self.x, other.y - self.y)


def integrate_body_displacement(pose: Pose2D, dx_body: float, dy_body: float, dtheta: float) -> Pose2D:
    """Move ``pose`` by a body-frame displacement travelled at constant twist (an exact arc, not Euler).

    ``dx_body``, ``dy_body`` [m] are the displacement integrated in the body frame at the start of the
    step (twist times dt); ``dtheta`` [rad] the rotation over the step.
    """
    if abs(dtheta) > 1e-9:
        a = math.sin(dtheta) / dtheta
        b = (1.0 - math.cos(dtheta)) / dtheta
    else:
        a = 1.0 - dtheta * dtheta / 6.0
        b = dtheta / 2.0
    lx = a * dx_body - b * dy_body
    ly = b * dx_body + a * dy_body
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return Pose2D(pose.x + c * lx - s * ly, pose.y + s * lx + c * ly, wrap_angle(pose.theta + dtheta))
