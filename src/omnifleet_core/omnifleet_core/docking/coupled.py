"""Coupled-body kinematics: two latched robots driven as one rigid body.

The pair's frame: its reference point is midway between the two centres, its heading is robot_a's
(robot_b has the same heading when docked). Offsets are the members' poses in the pair frame [m, rad].

A pair twist (vx, vy [m/s] in the pair frame, wz [rad/s]) moves a member at offset (px, py, phi) with
the velocity of that point of the rigid body, (vx - wz py, vy + wz px) in the pair frame, turned into
the member's frame by -phi; its yaw rate is wz. Each member's inverse kinematics (eq. 5.2) of that
twist gives its three wheel speeds, and all six agree with the one rigid motion: the members do not
fight (``rigid_residual_rad_s`` is 0 up to rounding).

``PairOdometry`` estimates the pair's pose from all six encoder increments: the least-squares rigid
displacement of the pair (the same fit the simulator uses for the motion); given the rotation from a
gyro (docking/gyro.py: the wheels cannot see the turn of a pair whose estimated body is slightly off
its true one), the translation only.

``LatchedMemberWheels`` gives a latched member's localization the wheel increments that describe how
the member really moved: while latched, its own three wheels do not (wheels whose speeds disagree
with the one rigid motion, e.g. through the motors' gain errors, slip against the latch), so their
increments are replaced by their projection, with the peer's, onto the pair's rigid motions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from omnifleet_core.docking.geometry import DockGeometry
from omnifleet_core.geometry import Pose2D, integrate_body_displacement
from omnifleet_core.kinematics import forward_kinematics, inverse_kinematics, wheel_matrix
from omnifleet_core.odometry import wrap_count_delta
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams

Twist = tuple[float, float, float]


def dead_zone_inverse(wheel_speeds_rad_s: np.ndarray, dead_zone: float, no_load_speed_rad_s: float,
                      linear_band_rad_s: float = 0.05) -> np.ndarray:
    """Wheel commands [rad/s] that make a motor with a PWM dead zone (fraction ``dead_zone`` of full
    duty) turn at the wanted speeds: w_cmd = sign(w) (z w0 + (1 - z)|w|), linear through zero within
    ``linear_band_rad_s`` so that tiny corrections do not chatter at +-z w0."""
    w = np.asarray(wheel_speeds_rad_s, dtype=float)
    z, w0 = dead_zone, no_load_speed_rad_s
    if z <= 0:
        return w.copy()
    mag = np.abs(w)
    out = np.sign(w) * (z * w0 + (1 - z) * mag)
    band = mag < linear_band_rad_s
    out[band] = w[band] * (z * w0 + (1 - z) * linear_band_rad_s) / linear_band_rad_s
    return out


def member_twist(pair_twist: Twist, offset: Pose2D) -> Twist:
    """Body twist of a member at ``offset`` (pair frame) when the pair moves with ``pair_twist``."""
    vx, vy, wz = pair_twist
    px, py = vx - wz * offset.y, vy + wz * offset.x
    c, s = math.cos(offset.theta), math.sin(offset.theta)
    return (c * px + s * py, -s * px + c * py, wz)


@dataclass(frozen=True)
class CoupledBody:
    """A latched pair: the members' offsets in the pair frame and their drive limits."""

    offset_a: Pose2D
    offset_b: Pose2D
    params: RobotParams = DEFAULT_ROBOT
    footprint_radius_m: float = 0.30

    @classmethod
    def from_relative(cls, relative_b_in_a: Pose2D, params: RobotParams = DEFAULT_ROBOT) -> 'CoupledBody':
        """The pair of robot_a and robot_b at ``relative_b_in_a`` (robot_b's pose in robot_a's
        frame, e.g. as latched): reference point at the midpoint, heading robot_a's."""
        mid = Pose2D(0.5 * relative_b_in_a.x, 0.5 * relative_b_in_a.y, 0.0)
        a = Pose2D().relative_to(mid)
        b = relative_b_in_a.relative_to(mid)
        radius = 0.5 * math.hypot(relative_b_in_a.x, relative_b_in_a.y) + params.footprint_radius_m
        return cls(a, b, params, radius)

    @classmethod
    def docked(cls, geometry: DockGeometry) -> 'CoupledBody':
        """The nominal pair of a dock mode (robot_b exactly at its docked offset)."""
        return cls.from_relative(geometry.docked_offset, geometry.params)

    # Poses ---------------------------------------------------------------------------------------
    def pair_pose_from_a(self, pose_a: Pose2D) -> Pose2D:
        return pose_a.compose(Pose2D().relative_to(self.offset_a))

    def pair_pose_from_b(self, pose_b: Pose2D) -> Pose2D:
        return pose_b.compose(Pose2D().relative_to(self.offset_b))

    def pair_pose(self, pose_a: Pose2D, pose_b: Pose2D) -> Pose2D:
        """The pair pose from both members' poses (same frame): the mean of the two implied poses,
        heading averaged on the circle."""
        pa, pb = self.pair_pose_from_a(pose_a), self.pair_pose_from_b(pose_b)
        theta = math.atan2(math.sin(pa.theta) + math.sin(pb.theta),
                           math.cos(pa.theta) + math.cos(pb.theta))
        return Pose2D(0.5 * (pa.x + pb.x), 0.5 * (pa.y + pb.y), theta)

    def member_poses(self, pair_pose: Pose2D) -> tuple[Pose2D, Pose2D]:
        return pair_pose.compose(self.offset_a), pair_pose.compose(self.offset_b)

    # Twists --------------------------------------------------------------------------------------
    def member_twists(self, pair_twist: Twist) -> tuple[Twist, Twist]:
        """Each member's body twist for the pair twist (they agree with one rigid motion)."""
        return member_twist(pair_twist, self.offset_a), member_twist(pair_twist, self.offset_b)

    def wheel_speeds(self, pair_twist: Twist) -> np.ndarray:
        """The six wheel speeds [rad/s] (robot_a's three, then robot_b's) for the pair twist."""
        ta, tb = self.member_twists(pair_twist)
        return np.concatenate([inverse_kinematics(*ta, self.params),
                               inverse_kinematics(*tb, self.params)])

    def saturate(self, pair_twist: Twist, limit_rad_s: float | None = None) -> tuple[Twist, float]:
        """Scale the pair twist by one factor so that none of the six wheels exceeds the limit;
        returns (twist, scale in (0, 1])."""
        limit = self.params.max_wheel_speed_rad_s if limit_rad_s is None else limit_rad_s
        peak = float(np.max(np.abs(self.wheel_speeds(pair_twist))))
        scale = 1.0 if peak <= limit else limit / peak
        return tuple(v * scale for v in pair_twist), scale

    def member_commands(self, pair_twist: Twist, dead_zone: float = 0.0) -> tuple[Twist, Twist]:
        """What to send each member's bridge (body twists on cmd_vel) for the pair twist: saturated
        at the wheel limit over all six wheels and, with a PWM dead zone, pre-compensated per wheel
        (the bridge's inverse kinematics then yields exactly the compensated wheel speeds)."""
        p = self.params
        limit = p.max_wheel_speed_rad_s
        if dead_zone > 0:
            # Keep the compensated speed within the limit: |w| <= (limit - z w0) / (1 - z).
            limit = (limit - dead_zone * p.no_load_speed_rad_s) / (1 - dead_zone)
        twist, _ = self.saturate(pair_twist, limit)
        out = []
        for t in self.member_twists(twist):
            wheels = dead_zone_inverse(inverse_kinematics(*t, p), dead_zone, p.no_load_speed_rad_s)
            out.append(forward_kinematics(wheels, p))
        return out[0], out[1]

    def rigid_residual_rad_s(self, wheels_a: Sequence[float], wheels_b: Sequence[float]) -> float:
        """RMS [rad/s] over the six wheels of the part of their speeds that no rigid motion of the
        pair produces (the members' fight; 0 when they agree)."""
        rigid = self.rigid_matrix() / self.params.wheel_radius_m
        w = np.concatenate([np.asarray(wheels_a, float), np.asarray(wheels_b, float)])
        fitted = rigid @ (np.linalg.pinv(rigid) @ w)
        return float(np.sqrt(np.mean((w - fitted) ** 2)))

    def rigid_projector(self) -> np.ndarray:
        """(6, 6): the orthogonal projection of six wheel increments (robot_a's three, then
        robot_b's) onto the increments of rigid motions of the pair (the least-squares fit the
        simulator and ``PairOdometry`` use)."""
        rigid = self.rigid_matrix()
        return rigid @ np.linalg.pinv(rigid)

    def rigid_matrix(self) -> np.ndarray:
        """(6, 3): rim speeds [m/s] of the six wheels per pair twist."""
        m = wheel_matrix(self.params.wheel_base_m)
        rows = []
        for offset in (self.offset_a, self.offset_b):
            cols = [member_twist(tuple(np.eye(3)[k]), offset) for k in range(3)]
            rows.append(m @ np.array(cols).T)
        return np.vstack(rows)


class PairOdometry:
    """The pair's pose (odom/map frame) from the six cumulative encoder counts (16-bit wrap), or,
    with ``in_radians``, from the six cumulative wheel angles [rad] (e.g. sensor_msgs/JointState)."""

    def __init__(self, body: CoupledBody, pose: Pose2D,
                 counts_a: Sequence[float], counts_b: Sequence[float], in_radians: bool = False):
        self.body = body
        self.pose = pose
        self.in_radians = in_radians
        rigid = body.rigid_matrix()
        self._fit = np.linalg.pinv(rigid)
        self._fit_translation = np.linalg.pinv(rigid[:, :2])
        self._rotation_column = rigid[:, 2]
        self._last = np.concatenate([np.asarray(counts_a, float), np.asarray(counts_b, float)])

    def update(self, counts_a: Sequence[float], counts_b: Sequence[float],
               rotation_rad: float | None = None) -> Pose2D:
        """The pose after the increments since the last update. ``rotation_rad``: the pair's
        rotation over them from a gyro (docking/gyro.py); the translation is then the least-squares
        fit of the six wheels given that rotation. Without it, the fit's own rotation."""
        counts = np.concatenate([np.asarray(counts_a, float), np.asarray(counts_b, float)])
        if self.in_radians:
            dphi = counts - self._last
        else:
            rad_per_count = 2.0 * math.pi / self.body.params.counts_per_rev
            dphi = np.array([wrap_count_delta(c, p) for c, p in zip(counts, self._last)]) \
                * rad_per_count
        self._last = counts
        rim = dphi * self.body.params.wheel_radius_m
        if rotation_rad is None:
            dx, dy, dth = self._fit @ rim
        else:
            dth = float(rotation_rad)
            dx, dy = self._fit_translation @ (rim - self._rotation_column * dth)
        self.pose = integrate_body_displacement(self.pose, float(dx), float(dy), float(dth))
        return self.pose


class LatchedMemberWheels:
    """The wheel increments [rad] a latched member would show had it rolled without slip along the
    pair's least-squares rigid motion of all six wheels: what its single-robot localization filter
    should be fed while latched (its own increments include the slip of wheels fighting the latch).

    ``member`` is 0 for robot_a, 1 for robot_b. ``own_scale`` and ``peer_scale`` are the members'
    wheel radius scale factors (true / nominal radius, e.g. each one's localization estimate at
    latch): the fit is made on the wheels' ground displacements, as the plant's motion is, and the
    increment returned is in this member's nominal-radius wheel angles (a filter that multiplies by
    ``own_scale`` gets the fitted ground displacement back). Unscaled, radius errors of 1 % turn the
    fitted pair by 1-2 deg in a 4 m carry.
    ``increment`` takes both members' cumulative wheel angles [rad] and returns this member's
    increment since the previous call; the first call only sets the baseline (zero increment). A
    peer reading that has not changed since the last call contributes nothing now and its full
    increment later, so nothing is lost when the two members' readings arrive out of step.
    """

    def __init__(self, body: CoupledBody, member: int, own_scale: Sequence[float] = (1.0, 1.0, 1.0),
                 peer_scale: Sequence[float] = (1.0, 1.0, 1.0)):
        if member not in (0, 1):
            raise ValueError(f'member: 0 (robot_a) or 1 (robot_b), got {member!r}')
        own = np.asarray(own_scale, dtype=float)
        peer = np.asarray(peer_scale, dtype=float)
        for name, v in (('own_scale', own), ('peer_scale', peer)):
            if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.all(v > 0):
                raise ValueError(f'{name}: need 3 positive radius scale factors, got {v!r}')
        self.member = member
        self._rows = body.rigid_projector()[3 * member:3 * member + 3]
        self._own_scale = own
        self._scales = np.concatenate([own, peer] if member == 0 else [peer, own])
        self._last_own: np.ndarray | None = None
        self._last_peer: np.ndarray | None = None

    def increment(self, own_angles_rad: Sequence[float], peer_angles_rad: Sequence[float]) -> np.ndarray:
        own = np.asarray(own_angles_rad, dtype=float)
        peer = np.asarray(peer_angles_rad, dtype=float)
        if own.shape != (3,) or peer.shape != (3,):
            raise ValueError(f'wheel angles: need 3 per member, got {own.shape} and {peer.shape}')
        if self._last_own is None:
            self._last_own, self._last_peer = own, peer
            return np.zeros(3)
        d_own, d_peer = own - self._last_own, peer - self._last_peer
        self._last_own, self._last_peer = own, peer
        six = np.concatenate([d_own, d_peer] if self.member == 0 else [d_peer, d_own])
        return (self._rows @ (six * self._scales)) / self._own_scale
