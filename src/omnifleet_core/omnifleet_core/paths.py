"""Waypoint paths: the seed report's four test paths (section 5.5), untuned test paths, YAML files.

A path is a list of poses (x, y [m], theta [rad], odom/map frame); the robot starts at the first pose
and visits the others in order. The report's figures are in cm and degrees; converted here.

YAML file format (the same structure as the NavigateWaypoints action goal)::

    waypoints:
      - {x: 0.0, y: 0.0, theta: 0.0}
      - {x: 2.0, y: 0.0, theta: 1.5708}
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

from omnifleet_core.geometry import Pose2D
from omnifleet_core.yaml_io import safe_load

CM = 0.01


def _cm(points: list[tuple[float, float, float]]) -> list[Pose2D]:
    """(x [cm], y [cm], theta [rad]) -> poses in metres."""
    return [Pose2D(x * CM, y * CM, th) for x, y, th in points]


def straight_path() -> list[Pose2D]:
    """Report 5.5.1: (0, 0, 0) to (1000 cm, 1000 cm, 0.7853 rad), i.e. turning 45 deg on the way."""
    return _cm([(0, 0, 0.0), (1000, 1000, math.pi / 4)])


def square_path() -> list[Pose2D]:
    """Report 5.5.2: a square of side 200 cm, heading 0 throughout."""
    return _cm([(0, 0, 0), (0, 200, 0), (200, 200, 0), (200, 0, 0), (0, 0, 0)])


def hexagram_path() -> list[Pose2D]:
    """Report 5.5.2 (coordinates as read in the notes of report.md), heading 0 throughout."""
    return _cm([(600, 200, 0), (400, 400, 0), (200, 400, 0), (400, 600, 0), (200, 800, 0),
                (400, 800, 0), (600, 1000, 0), (800, 800, 0), (1000, 800, 0), (800, 600, 0),
                (1000, 400, 0), (800, 400, 0), (600, 200, 0)])


def circle_path(segments: int = 126) -> list[Pose2D]:
    """Report 5.5.2: circle of radius 200 cm about (400, 400) cm, counter-clockwise from (600, 400),
    as ``segments`` straight segments, heading 0 throughout."""
    if segments < 3:
        raise ValueError(f'segments must be >= 3, got {segments}')
    return [Pose2D(4.0 + 2.0 * math.cos(2 * math.pi * k / segments),
                   4.0 + 2.0 * math.sin(2 * math.pi * k / segments), 0.0)
            for k in range(segments + 1)]


def turn_and_translate_path() -> list[Pose2D]:
    """Untuned: every leg turns the robot by 90 to 180 deg while it translates (and one leg in place)."""
    return [Pose2D(0, 0, 0), Pose2D(1.5, 0, math.pi / 2), Pose2D(1.5, 1.2, -math.pi / 2),
            Pose2D(0.3, 1.8, math.pi), Pose2D(0.3, 1.8, 0.0), Pose2D(0, 0, -3 * math.pi / 4)]


def uneven_legs_path() -> list[Pose2D]:
    """Untuned: legs from 5 cm to 3 m, at odd angles, heading held at 0.3 rad."""
    pts = [(0, 0), (3.0, 0.4), (3.05, 0.45), (2.9, 0.6), (1.0, 1.9), (1.1, 1.95), (0.2, 0.5),
           (0.25, 0.3)]
    return [Pose2D(x, y, 0.3) for x, y in pts]


def acute_corners_path() -> list[Pose2D]:
    """Untuned: a zig-zag with 20 to 35 deg corners (the robot nearly reverses at each)."""
    pts = [(0, 0), (2.0, 0.4), (0.2, 0.9), (2.2, 1.6), (0.0, 1.9), (1.8, 2.8)]
    return [Pose2D(x, y, 0.0) for x, y in pts]


REPORT_PATHS: dict[str, Callable[[], list[Pose2D]]] = {
    'straight': straight_path, 'square': square_path, 'hexagram': hexagram_path,
    'circle': circle_path}
UNTUNED_PATHS: dict[str, Callable[[], list[Pose2D]]] = {
    'turn_translate': turn_and_translate_path, 'uneven_legs': uneven_legs_path,
    'acute_corners': acute_corners_path}
ALL_PATHS = {**REPORT_PATHS, **UNTUNED_PATHS}

# Table 5.1 of the report: maximum deviation [m] of the seed controller on the real robot.
PAPER_MAX_DEVIATION_M = {'straight': 0.312, 'square': 0.0352, 'hexagram': 0.036, 'circle': 0.0266}
PAPER_RMSE_M = {'straight': 0.00237, 'square': 0.00017, 'hexagram': 0.00009, 'circle': 0.00017}


def named_path(name: str) -> list[Pose2D]:
    """One of the built-in paths by name; an unknown name is an error listing the known ones."""
    if name not in ALL_PATHS:
        raise ValueError(f'path: unknown name {name!r}; known: {", ".join(ALL_PATHS)}')
    return ALL_PATHS[name]()


def waypoints_from_data(data: object, source: str = 'waypoints') -> list[Pose2D]:
    """Poses from ``{'waypoints': [{'x':, 'y':, 'theta':}, ...]}``; at least two entries."""
    if not isinstance(data, dict) or 'waypoints' not in data:
        raise ValueError(f'{source}: expected a mapping with a "waypoints" list')
    items = data['waypoints']
    if not isinstance(items, list) or len(items) < 2:
        raise ValueError(f'{source}: "waypoints" must be a list of at least 2 poses '
                         '(the start pose, then the targets)')
    poses = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ValueError(f'{source}: waypoints[{i}] must be a mapping with x, y, theta')
        unknown = set(item) - {'x', 'y', 'theta'}
        if unknown:
            raise ValueError(f'{source}: waypoints[{i}] has unknown keys {sorted(unknown)}; '
                             'known: x, y, theta')
        values = []
        for key in ('x', 'y', 'theta'):
            value = item.get(key, 0.0 if key == 'theta' else None)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f'{source}: waypoints[{i}].{key} must be a finite number, '
                                 f'got {value!r}')
            values.append(float(value))
        poses.append(Pose2D(*values))
    return poses


def load_waypoints(path: str | Path) -> list[Pose2D]:
    """Read a YAML waypoint file (see the module docstring)."""
    with open(path, encoding='utf-8') as f:
        data = safe_load(f)
    return waypoints_from_data(data, str(path))


def path_length_m(poses: list[Pose2D]) -> float:
    return sum(a.distance_to(b) for a, b in zip(poses, poses[1:]))
