"""The fused pose source of the offline tracker (tracking.py's ``PoseSource`` seam) over the simulator.

``FusedPoseSource`` attaches the simulated sensors (sim/sensors.py) to the run's plant, lets the robot
stand still for ``standstill_s`` first (the gyro's bias is measured at rest, as a robot does at power
up) and then, every control tick, feeds the measurements that arrived to the localization filter and
returns its pose estimate (map frame). It reads only what the robot senses, never the true pose.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from omnifleet_core.estimation.ekf import (LocalizationConfig, LocalizationFilter,
                                           config_for_profile)
from omnifleet_core.estimation.measurements import FiducialSighting
from omnifleet_core.geometry import Pose2D
from omnifleet_core.sim.plant import Plant
from omnifleet_core.sim.sensors import RobotSensors
from omnifleet_core.yaml_io import safe_load


@dataclass(frozen=True)
class WheelCalibration:
    """Wheel radius scale factors (true / nominal) and their standard deviations, from
    ``omnifleet calibrate`` (its YAML/JSON file holds ``radius_scale`` and ``radius_scale_sigma``)."""

    radius_scale: tuple[float, float, float]
    radius_scale_sigma: tuple[float, float, float]

    @classmethod
    def load(cls, path: Path) -> 'WheelCalibration':
        data = safe_load(Path(path).read_text(encoding='utf-8'))
        try:
            scale = tuple(float(v) for v in data['radius_scale'])
            sigma = tuple(float(v) for v in data['radius_scale_sigma'])
        except (TypeError, KeyError, ValueError) as exc:
            raise ValueError(f'{path}: need radius_scale and radius_scale_sigma (3 numbers each), '
                             f'as omnifleet calibrate writes them ({exc})') from exc
        if len(scale) != 3 or len(sigma) != 3 or not all(0.5 < s < 1.5 for s in scale) \
                or not all(0 < s < 0.5 for s in sigma):
            raise ValueError(f'{path}: radius_scale must be 3 numbers near 1 and '
                             f'radius_scale_sigma 3 positive numbers, got {scale}, {sigma}')
        return cls(scale, sigma)


class FusedPoseSource:
    """Encoders + gyro + floor fiducials, fused by ``LocalizationFilter``."""

    name = 'fused'

    def __init__(self, config: LocalizationConfig | None = None, standstill_s: float = 2.0,
                 calibration: WheelCalibration | None = None, use_fiducials: bool = True):
        if standstill_s < 0:
            raise ValueError(f'standstill_s must be >= 0, got {standstill_s}')
        self.config = config
        self.standstill_s = standstill_s
        self.calibration = calibration
        self.use_fiducials = use_fiducials
        self.sensors: RobotSensors | None = None
        self.filter: LocalizationFilter | None = None

    def reset(self, plant: Plant, pose: Pose2D) -> None:
        if self.sensors is not None:
            self.sensors.detach()
        config = self.config or config_for_profile(plant.profile, plant.params)
        self.sensors = RobotSensors(plant)
        options = {}
        if self.calibration is not None:
            options = {'radius_scale': self.calibration.radius_scale,
                       'radius_scale_sigma': self.calibration.radius_scale_sigma}
        self.filter = LocalizationFilter(pose, plant.time_s, config,
                                         counts=tuple(float(c) for c in plant.encoder_counts()),
                                         **options)
        if self.standstill_s > 0:
            plant.stop()
            plant.step(self.standstill_s)
            self._feed()

    def update(self, plant: Plant, dt_s: float) -> Pose2D:
        self._feed()
        return self.filter.pose

    def _feed(self) -> None:
        for m in self.sensors.take():
            if not self.use_fiducials and isinstance(m, FiducialSighting):
                continue
            self.filter.add(m)
