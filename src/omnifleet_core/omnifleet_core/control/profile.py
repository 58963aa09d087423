"""The tracker's reference: a point moving along the waypoint polyline with a velocity profile.

Each segment (previous target a -> target b) is parameterised by an effective length
``l = max(|b - a|, L |dtheta|)`` [m]: the reference moves along it at speed v [m/s of l], its position
goes from a to b and its heading from a.theta to a.theta + dtheta (shortest way) in proportion, so
turning while translating spreads the turn over the leg, and a turn in place (|b - a| = 0) moves the
wheel rims at v. Per unit of l the reference's twist is the segment's ``direction``
(dx/l, dy/l, dtheta/l) (world frame).

Speed limits: per segment, the translation speed limit and a wheel budget (rim speed |v_xy| + L|w|
below ``wheel_speed_limit_mps``); at each vertex the jump of the velocity vector (translation and
L * turn rate) stays below ``corner_jump_mps``, so that sharp corners are taken almost at rest and
gentle ones (a 126-gon) at full speed; the last vertex is a stop; an acceleration limit between them
(a backward pass gives the speed allowed at each segment's end). Timed waypoints: the reference does
not reach waypoint j before ``earliest_arrival_s[j]`` (its speed is capped at distance / time left).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from omnifleet_core.geometry import Pose2D, wrap_angle

_EPS_M = 1e-6


@dataclass(frozen=True)
class Segment:
    start: Pose2D
    end: Pose2D
    length_m: float          # translation length |b - a|
    turn_rad: float          # heading change, shortest way
    effective_m: float       # parameter length l
    speed_cap_mps: float     # speed limit along l on this segment

    @property
    def direction(self) -> tuple[float, float, float]:
        """World-frame twist per unit speed: (vx, vy [m/s], wz [rad/s]) for v = 1 m/s along l."""
        if self.effective_m < _EPS_M:
            return (0.0, 0.0, 0.0)
        return ((self.end.x - self.start.x) / self.effective_m,
                (self.end.y - self.start.y) / self.effective_m, self.turn_rad / self.effective_m)

    def tangent(self) -> tuple[float, float] | None:
        """Unit vector of travel, or None for a turn in place."""
        if self.length_m < _EPS_M:
            return None
        return ((self.end.x - self.start.x) / self.length_m, (self.end.y - self.start.y) / self.length_m)

    def pose_at(self, u_m: float) -> Pose2D:
        f = 0.0 if self.effective_m < _EPS_M else min(1.0, max(0.0, u_m / self.effective_m))
        return Pose2D(self.start.x + f * (self.end.x - self.start.x),
                      self.start.y + f * (self.end.y - self.start.y),
                      wrap_angle(self.start.theta + f * self.turn_rad))


@dataclass
class ReferenceState:
    segment: int = 0         # index of the segment the reference is on (= target index)
    u_m: float = 0.0         # progress along that segment's effective length
    speed_mps: float = 0.0   # speed along the effective length
    finished: bool = False   # at rest on the last waypoint


class PathProfile:
    """Segments, their speed caps and the speed allowed at each segment's end."""

    def __init__(self, start: Pose2D, waypoints: Sequence[Pose2D], max_speed_mps: float,
                 accel_mps2: float, corner_jump_mps: float, wheel_speed_limit_mps: float,
                 wheel_base_m: float):
        if max_speed_mps <= 0 or accel_mps2 <= 0 or corner_jump_mps <= 0 or wheel_speed_limit_mps <= 0:
            raise ValueError('max_speed_mps, accel_mps2, corner_jump_mps and wheel_speed_limit_mps '
                             'must be > 0')
        self.accel_mps2 = accel_mps2
        self.segments: list[Segment] = []
        a = start
        for b in waypoints:
            length = a.distance_to(b)
            turn = wrap_angle(b.theta - a.theta)
            eff = max(length, wheel_base_m * abs(turn))
            cap = math.inf
            if length > _EPS_M:
                cap = max_speed_mps * eff / length
            if eff > _EPS_M:
                cap = min(cap, wheel_speed_limit_mps * eff / (length + wheel_base_m * abs(turn)))
            self.segments.append(Segment(a, b, length, turn, eff, cap))
            a = b
        self.wheel_base_m = wheel_base_m
        n = len(self.segments)
        vertex = [0.0] * n          # speed allowed when crossing the end of segment i
        for i in range(n - 1):
            d0, d1 = self.segments[i].direction, self.segments[i + 1].direction
            jump = math.sqrt((d0[0] - d1[0]) ** 2 + (d0[1] - d1[1]) ** 2
                             + (wheel_base_m * (d0[2] - d1[2])) ** 2)
            v = min(self.segments[i].speed_cap_mps, self.segments[i + 1].speed_cap_mps)
            if jump > 1e-12:
                v = min(v, corner_jump_mps / jump)
            vertex[i] = v
        for i in range(n - 2, -1, -1):
            vertex[i] = min(vertex[i], math.sqrt(vertex[i + 1] ** 2
                                                 + 2 * accel_mps2 * self.segments[i + 1].effective_m))
        self.end_speed_mps = vertex

    def speed_limit(self, state: ReferenceState, dt_s: float) -> float:
        """Highest speed for the next step of ``dt_s`` that can still brake to the segment end's
        speed (discrete braking: v <= -a dt/2 + sqrt((a dt/2)^2 + v_end^2 + 2 a d))."""
        seg = self.segments[state.segment]
        d = max(0.0, seg.effective_m - state.u_m)
        half = 0.5 * self.accel_mps2 * dt_s
        brake = -half + math.sqrt(half * half + self.end_speed_mps[state.segment] ** 2
                                  + 2.0 * self.accel_mps2 * d)
        return min(seg.speed_cap_mps, brake)

    def advance(self, state: ReferenceState, dt_s: float, speed_cap_mps: float = math.inf) -> None:
        """Move the reference by ``dt_s`` [s], accelerating at most ``accel_mps2``, its speed also
        capped by ``speed_cap_mps`` (timing, saturation, lead limit)."""
        if state.finished or dt_s <= 0:
            return
        v = min(state.speed_mps + self.accel_mps2 * dt_s, self.speed_limit(state, dt_s),
                max(0.0, speed_cap_mps))
        v = max(v, 0.0)
        state.speed_mps = v
        travel = v * dt_s
        while True:
            seg = self.segments[state.segment]
            room = seg.effective_m - state.u_m
            if travel < room:
                state.u_m += travel
                return
            travel -= room
            if state.segment == len(self.segments) - 1:
                state.u_m = seg.effective_m
                state.speed_mps = 0.0
                state.finished = True
                return
            state.segment += 1
            state.u_m = 0.0

    def pose(self, state: ReferenceState) -> Pose2D:
        return self.segments[state.segment].pose_at(state.u_m)

    def twist(self, state: ReferenceState) -> tuple[float, float, float]:
        """World-frame reference twist (vx, vy [m/s], wz [rad/s])."""
        dx, dy, dth = self.segments[state.segment].direction
        v = state.speed_mps
        return (v * dx, v * dy, v * dth)

    def distance_to_vertex(self, state: ReferenceState, index: int) -> float:
        """Effective distance [m] from the reference to the end of segment ``index`` (0 if passed)."""
        if index < state.segment:
            return 0.0
        d = self.segments[state.segment].effective_m - state.u_m
        for j in range(state.segment + 1, index + 1):
            d += self.segments[j].effective_m
        return max(0.0, d)
