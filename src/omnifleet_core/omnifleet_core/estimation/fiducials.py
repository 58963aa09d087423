"""The floor fiducial map: a code printed at every grid cell centre, axes along the map's.

Cell (col, row) has its centre at ((col + 0.5) s, (row + 0.5) s) in the map frame for cell size s
(the planning grid's convention), so a sighting's (col, row) names the code and its known pose.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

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
