"""Docking geometry: where robot_b ends relative to robot_a, its staging pose, and the errors.

Frames (REP-103): every relative pose here is robot_b's pose expressed in robot_a's body frame
(x forward, y left, heading counter-clockwise) [m, rad].

* ``DockMode.LATERAL``: robot_b ends beside robot_a on its +y side, same heading, centres
  ``contact_distance_m`` apart: docked offset (0, +d, 0). It approaches along -y.
* ``DockMode.LONGITUDINAL``: robot_b ends behind robot_a on its -x side, same heading: docked offset
  (-d, 0, 0). It approaches along +x.

The contact distance comes from the footprints: two round footprints of radius R touch when their
centres are 2 R apart (0.30 m by default).

Errors (``DockErrors``) are robot_b's pose against its docked pose, in robot_a's frame: ``longitudinal``
along robot_a's x axis, ``lateral`` along its y axis, ``heading`` the yaw difference. Along the approach
axis (y for LATERAL, x for LONGITUDINAL) the error is the remaining gap (positive = not yet in
contact); across it, the misalignment. ``gap_m`` and ``misalignment_m`` name them by role.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


class DockMode(enum.IntEnum):
    """The Dock action's ``mode`` (its constants MODE_LATERAL, MODE_LONGITUDINAL)."""

    LATERAL = 0
    LONGITUDINAL = 1


def dock_mode(value: int | str | DockMode) -> DockMode:
    """A DockMode from its number or name ('lateral', 'longitudinal'); errors list the known ones."""
    if isinstance(value, str):
        try:
            return DockMode[value.strip().upper()]
        except KeyError:
            raise ValueError(f'mode: unknown {value!r}; known: lateral, longitudinal') from None
    try:
        return DockMode(int(value))
    except ValueError:
        raise ValueError(f'mode: unknown {value!r}; known: 0 (lateral), 1 (longitudinal)') from None


@dataclass(frozen=True)
class DockErrors:
    """robot_b's pose error against its docked pose, in robot_a's frame [m, rad]."""

    longitudinal_m: float
    lateral_m: float
    heading_rad: float
    mode: DockMode

    @property
    def gap_m(self) -> float:
        """Error along the approach axis: distance still to close (negative = pressed past contact)."""
        return self.lateral_m if self.mode is DockMode.LATERAL else -self.longitudinal_m

    @property
    def misalignment_m(self) -> float:
        """Error across the approach axis [m] (signed, robot_a's frame)."""
        return self.longitudinal_m if self.mode is DockMode.LATERAL else self.lateral_m


@dataclass(frozen=True)
class DockGeometry:
    """The docked and staging poses of one mode, for robots of the given footprint."""

    mode: DockMode
    params: RobotParams = DEFAULT_ROBOT
    # How far beyond contact, along the approach axis, robot_b waits before aligning [m].
    staging_standoff_m: float = 0.15

    def __post_init__(self) -> None:
        object.__setattr__(self, 'mode', dock_mode(self.mode))
        if not (math.isfinite(self.staging_standoff_m) and 0 < self.staging_standoff_m <= 0.4):
            raise ValueError(f'staging_standoff_m must be in (0, 0.4] (the relative-pose sensor '
                             f'reads within 0.5 m), got {self.staging_standoff_m!r}')

    @property
    def contact_distance_m(self) -> float:
        """Centre-to-centre distance at contact: twice the footprint radius [m]."""
        return 2.0 * self.params.footprint_radius_m

    @property
    def outward(self) -> tuple[float, float]:
        """Unit vector in robot_a's frame from robot_a toward robot_b's docked position."""
        return (0.0, 1.0) if self.mode is DockMode.LATERAL else (-1.0, 0.0)

    def offset_at(self, gap_m: float) -> Pose2D:
        """robot_b's pose in robot_a's frame, aligned, with ``gap_m`` [m] left to contact."""
        ux, uy = self.outward
        d = self.contact_distance_m + gap_m
        return Pose2D(ux * d, uy * d, 0.0)

    @property
    def docked_offset(self) -> Pose2D:
        """robot_b's pose in robot_a's frame when docked."""
        return self.offset_at(0.0)

    @property
    def staging_offset(self) -> Pose2D:
        """robot_b's staging pose in robot_a's frame."""
        return self.offset_at(self.staging_standoff_m)

    def docked_pose(self, pose_a: Pose2D) -> Pose2D:
        """robot_b's docked pose in the frame of ``pose_a`` (map or odom)."""
        return pose_a.compose(self.docked_offset)

    def staging_pose(self, pose_a: Pose2D) -> Pose2D:
        """robot_b's staging pose in the frame of ``pose_a`` (map or odom)."""
        return pose_a.compose(self.staging_offset)

    def errors(self, relative_b_in_a: Pose2D) -> DockErrors:
        """robot_b's errors against its docked pose, from its pose in robot_a's frame."""
        ref = self.docked_offset
        return DockErrors(relative_b_in_a.x - ref.x, relative_b_in_a.y - ref.y,
                          wrap_angle(relative_b_in_a.theta - ref.theta), self.mode)

    def errors_from_poses(self, pose_a: Pose2D, pose_b: Pose2D) -> DockErrors:
        """The same from both poses in one frame."""
        return self.errors(pose_b.relative_to(pose_a))

    @property
    def pair_footprint_radius_m(self) -> float:
        """Radius [m] of the circle about the pair's reference point (midway between the centres)
        that covers both footprints: half the contact distance plus one footprint radius."""
        return 0.5 * self.contact_distance_m + self.params.footprint_radius_m
