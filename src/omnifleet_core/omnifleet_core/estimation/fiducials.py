"""The floor fiducial map: a code printed at every grid cell centre, axes along the map's.

Cell (col, row) has its centre at ((col + 0.5) s, (row + 0.5) s) in the map frame for cell size s
(the planning grid's convention), so a sighting's (col, row) names the code and its known pose.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from omnifleet_core.geometry import Pose2D


@dataclass(frozen=True)
class FiducialGrid:
    """Codes at the centres of square cells of ``cell_size_m`` [m]; code yaw 0 (map axes)."""

    cell_size_m: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cell_size_m) and self.cell_size_m > 0):
            raise ValueError(f'FiducialGrid.cell_size_m must be > 0, got {self.cell_size_m!r}')

    def code_pose(self, col: int, row: int) -> Pose2D:
        """The pose of code (col, row) in the map frame."""
        s = self.cell_size_m
        return Pose2D((col + 0.5) * s, (row + 0.5) * s, 0.0)

    def nearest_code(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(col, row) of the code nearest to the map point (x, y)."""
        s = self.cell_size_m
        return math.floor(x_m / s), math.floor(y_m / s)

    def codes_along(self, waypoints: Sequence[Pose2D],
                    view_radius_m: float) -> list[tuple[int, int]]:
        """The codes (col, row) within ``view_radius_m`` [m] of the straight legs between
        ``waypoints`` (map frame), in the order the legs first pass them: the codes a downward
        camera that sees codes within that radius of the robot centre can see on the path (an
        empty list: the fused pose runs on encoders and gyro alone)."""
        if not (math.isfinite(view_radius_m) and view_radius_m >= 0):
            raise ValueError(f'view_radius_m must be finite and >= 0, got {view_radius_m!r}')
        s = self.cell_size_m
        found: list[tuple[int, int]] = []
        for a, b in zip(waypoints, waypoints[1:]):
            dx, dy = b.x - a.x, b.y - a.y
            length_sq = dx * dx + dy * dy
            near = []
            cols = range(math.floor((min(a.x, b.x) - view_radius_m) / s - 0.5),
                         math.floor((max(a.x, b.x) + view_radius_m) / s - 0.5) + 2)
            rows = range(math.floor((min(a.y, b.y) - view_radius_m) / s - 0.5),
                         math.floor((max(a.y, b.y) + view_radius_m) / s - 0.5) + 2)
            for col in cols:
                for row in rows:
                    cx, cy = (col + 0.5) * s, (row + 0.5) * s
                    along = (cx - a.x) * dx + (cy - a.y) * dy
                    f = 0.0 if length_sq == 0 else min(1.0, max(0.0, along / length_sq))
                    if math.hypot(a.x + f * dx - cx, a.y + f * dy - cy) <= view_radius_m + 1e-12:
                        near.append((f, (col, row)))
            for _, code in sorted(near):
                if code not in found:
                    found.append(code)
        return found
