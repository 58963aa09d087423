"""The controller interface shared by the navigate_waypoints server and the offline tracker runner.

A controller is started with the list of target waypoints (map or odom frame, the same frame as the
poses it is then given) and the pose the robot starts from; each control tick it gets the current
pose and returns a body twist (vx, vy [m/s] in the body frame, wz [rad/s]) within the wheel-speed
limits, and a status (current target index, signed cross-track error, distance remaining, done).

The path of the run is the polyline start pose -> waypoint 0 -> waypoint 1 -> ...; the cross-track
error is the distance from the pose to the segment between the previous and the current target
(positive when the robot is to the left of the segment's direction).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, Sequence

from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.paths import path_length_m
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


@dataclass(frozen=True)
class ControlCommand:
    """A body twist: vx, vy [m/s] in the body frame (x forward, y left), wz [rad/s]."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0


@dataclass(frozen=True)
class ControlStatus:
    """What the controller reports each tick."""

    target_index: int
    cross_track_error_m: float
    distance_remaining_m: float
    done: bool


def signed_cross_track(pose: Pose2D, a: Pose2D, b: Pose2D) -> float:
    """Signed distance [m] from ``pose`` to the segment a->b (positive left of a->b).

    Beyond the segment's ends the distance is to the nearer end point, signed by the side of the line.
    A zero-length segment gives the distance to its point (sign +).
    """
    dx, dy = b.x - a.x, b.y - a.y
    length2 = dx * dx + dy * dy
    px, py = pose.x - a.x, pose.y - a.y
    if length2 < 1e-18:
        return math.hypot(px, py)
    t = max(0.0, min(1.0, (px * dx + py * dy) / length2))
    dist = math.hypot(px - t * dx, py - t * dy)
    side = dx * py - dy * px
    return dist if side >= 0 else -dist


def goal_time_limit_s(poses: Sequence[Pose2D], max_speed_mps: float,
                      earliest_arrival_s: Sequence[float] = ()) -> float:
    """Generous time limit [s] of a run through ``poses`` (start pose first): three times the path at
    ``max_speed_mps``, 3 s per radian of turning, plus 20 s, counted from the last earliest arrival
    [s]: only a robot that cannot get there runs out of it (a slow one, turning in place, has time)."""
    length = path_length_m(list(poses))
    turning = sum(abs(wrap_angle(b.theta - a.theta)) for a, b in zip(poses, poses[1:]))
    return 3.0 * length / max_speed_mps + 3.0 * turning + 20.0 + max(list(earliest_arrival_s) or [0.0])


def describe_miss(pose: Pose2D, goal: Pose2D) -> str:
    """How far ``pose`` is from ``goal`` (position [mm], heading [deg]), for a timeout's message."""
    heading = math.degrees(abs(wrap_angle(goal.theta - pose.theta)))
    return f'{pose.distance_to(goal) * 1000:.1f} mm and {heading:.1f} deg from the last waypoint'


class WaypointController(ABC):
    """Base class: keeps the target list, the current index and the path geometry."""

    name = 'base'

    def __init__(self, params: RobotParams = DEFAULT_ROBOT):
        self.params = params
        self.waypoints: list[Pose2D] = []
        self._tail_m: list[float] = []       # path length from waypoint i to the last [m]
        self.start_pose = Pose2D()
        self.index = 0
        self.max_speed_mps = 0.2
        self.position_tolerance_m = 0.01
        self.heading_tolerance_rad = 0.02
        self.earliest_arrival_s: list[float] | None = None
        # The control loop's round trip [s] (pose measured -> command acting) as the caller measures
        # it; 0 = negligible. A controller may slow down and soften its feedback when it is long.
        self.loop_delay_s = 0.0

    def start(self, waypoints: Sequence[Pose2D], pose: Pose2D, max_speed_mps: float = 0.2,
              position_tolerance_m: float = 0.01, heading_tolerance_rad: float = 0.02,
              earliest_arrival_s: Sequence[float] | None = None) -> None:
        """Begin a run from ``pose`` through ``waypoints`` (at least one)."""
        if not waypoints:
            raise ValueError('waypoints: need at least one waypoint')
        if earliest_arrival_s is not None and len(earliest_arrival_s) not in (0, len(waypoints)):
            raise ValueError(f'earliest_arrival_s: need 0 or {len(waypoints)} entries, '
                             f'got {len(earliest_arrival_s)}')
        self.waypoints = list(waypoints)
        tail = [0.0] * len(self.waypoints)
        for j in range(len(self.waypoints) - 2, -1, -1):
            tail[j] = tail[j + 1] + self.waypoints[j].distance_to(self.waypoints[j + 1])
        self._tail_m = tail
        self.start_pose = pose
        self.index = 0
        self.max_speed_mps = max_speed_mps
        self.position_tolerance_m = position_tolerance_m
        self.heading_tolerance_rad = heading_tolerance_rad
        self.earliest_arrival_s = list(earliest_arrival_s) if earliest_arrival_s else None
        self._on_start()

    def _on_start(self) -> None:
        """Hook for subclasses: reset internal state."""

    @abstractmethod
    def update(self, pose: Pose2D, t_s: float, dt_s: float) -> tuple[ControlCommand, ControlStatus]:
        """One control tick: ``t_s`` [s] since start, ``dt_s`` [s] measured since the last tick."""

    # Geometry shared by the controllers ---------------------------------------------------------
    def segment(self, index: int | None = None) -> tuple[Pose2D, Pose2D]:
        """The segment (previous target, current target) for target ``index``."""
        i = self.index if index is None else index
        a = self.start_pose if i == 0 else self.waypoints[i - 1]
        return a, self.waypoints[i]

    def cross_track(self, pose: Pose2D) -> float:
        a, b = self.segment()
        return signed_cross_track(pose, a, b)

    def distance_remaining(self, pose: Pose2D) -> float:
        """Along the path: to the current target, then from waypoint to waypoint [m]."""
        i = min(self.index, len(self.waypoints) - 1)
        return pose.distance_to(self.waypoints[i]) + self._tail_m[i]

    def status(self, pose: Pose2D, done: bool) -> ControlStatus:
        return ControlStatus(self.index, self.cross_track(pose), self.distance_remaining(pose), done)


_REGISTRY: dict[str, Callable[..., WaypointController]] = {}


def register(name: str, factory: Callable[..., WaypointController]) -> None:
    """Make a controller available to ``make_controller`` under ``name``."""
    _REGISTRY[name] = factory


def controller_names() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def make_controller(name: str, params: RobotParams = DEFAULT_ROBOT, **options) -> WaypointController:
    """A new controller by name; an unknown name is an error that lists the known ones."""
    _load_builtin()
    if name not in _REGISTRY:
        raise ValueError(f'controller: unknown name {name!r}; known: {", ".join(sorted(_REGISTRY))}')
    return _REGISTRY[name](params=params, **options)


def _load_builtin() -> None:
    # Imported here to register them without import cycles.
    import importlib
    for module in ('seed', 'tracker'):
        try:
            importlib.import_module(f'omnifleet_core.control.{module}')
        except ModuleNotFoundError as exc:
            if exc.name != f'omnifleet_core.control.{module}':
                raise
