"""Calibration of the wheel radii and the gyro bias: a driving pattern, run through the same filter.

The pattern (``calibration_pattern``) stands still (the gyro bias, from a rotation known to be zero),
translates along six directions 60 degrees apart, each followed by its reverse (the three radius
ratios: the gyro sees the rotation the encoders wrongly report), and spins in place both ways (the
common scale: the gyro measures the true turn, the encoders the wheel-radius-scaled one), with stops
in between that re-measure the bias. The localization filter estimates the radius scales and the
bias on line throughout; the result is its final estimate and standard deviations.

``CalibrationRobot`` is the seam to a robot: ``command(vx, vy, wz)`` a body twist, ``advance(dt)``
let ``dt`` seconds pass, ``take()`` the measurements that arrived. ``SimulatedCalibrationRobot``
implements it over the plant simulator and its sensors; a hardware driver implements the same three
calls over the serial link.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

from omnifleet_core.estimation.ekf import LocalizationConfig, LocalizationFilter
from omnifleet_core.estimation.measurements import Measurement
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics, saturate_wheel_speeds
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


@dataclass(frozen=True)
class PatternStep:
    """Hold the body twist (vx, vy [m/s], wz [rad/s]) for ``duration_s`` [s]."""

    vx: float
    vy: float
    wz: float
    duration_s: float


def calibration_pattern(speed_mps: float = 0.15, leg_s: float = 2.0, turn_rate_rad_s: float = 1.5,
                        turns: float = 2.0, stop_s: float = 1.0, initial_stop_s: float = 3.0,
                        repeats: int = 2) -> list[PatternStep]:
    """The driving pattern; it returns to its start (every leg has its reverse)."""
    steps = [PatternStep(0.0, 0.0, 0.0, initial_stop_s)]
    spin_s = 2.0 * math.pi * turns / turn_rate_rad_s
    for _ in range(repeats):
        for k in range(3):
            a = k * math.pi / 3.0
            for sign in (1.0, -1.0):
                steps.append(PatternStep(sign * speed_mps * math.cos(a), sign * speed_mps * math.sin(a),
                                         0.0, leg_s))
                steps.append(PatternStep(0.0, 0.0, 0.0, stop_s))
        for sign in (1.0, -1.0):
            steps.append(PatternStep(0.0, 0.0, sign * turn_rate_rad_s, spin_s))
            steps.append(PatternStep(0.0, 0.0, 0.0, stop_s))
    return steps


def pattern_duration_s(steps: Sequence[PatternStep]) -> float:
    return sum(s.duration_s for s in steps)


class CalibrationRobot(Protocol):
    """What calibration needs from a robot (simulated or real)."""

    def command(self, vx: float, vy: float, wz: float) -> None:
        """Drive with this body twist until the next command."""

    def advance(self, duration_s: float) -> None:
        """Let ``duration_s`` [s] pass (simulation: step the plant; hardware: wait)."""

    def take(self) -> list[Measurement]:
        """The measurements that arrived since the last call, in arrival order."""

    def start_state(self) -> tuple[float, tuple[float, float, float]]:
        """(time [s], cumulative encoder counts) now, before driving."""


@dataclass(frozen=True)
class CalibrationResult:
    """The estimate after the pattern (the filter's mean and standard deviation)."""

    wheel_radius_m: tuple[float, float, float]
    wheel_radius_sigma_m: tuple[float, float, float]
    radius_scale: tuple[float, float, float]
    radius_scale_sigma: tuple[float, float, float]
    gyro_bias_rad_s: float
    gyro_bias_sigma_rad_s: float
    duration_s: float
    fiducials_used: int

    def to_dict(self) -> dict:
        return {'wheel_radius_m': list(self.wheel_radius_m),
                'wheel_radius_sigma_m': list(self.wheel_radius_sigma_m),
                'radius_scale': list(self.radius_scale),
                'radius_scale_sigma': list(self.radius_scale_sigma),
                'gyro_bias_rad_s': self.gyro_bias_rad_s,
                'gyro_bias_sigma_rad_s': self.gyro_bias_sigma_rad_s,
                'duration_s': self.duration_s, 'fiducials_used': self.fiducials_used}


def run_calibration(robot: CalibrationRobot, config: LocalizationConfig = LocalizationConfig(),
                    steps: Sequence[PatternStep] | None = None, tick_s: float = 0.05,
                    start_pose: Pose2D = Pose2D()) -> tuple[CalibrationResult, LocalizationFilter]:
    """Drive the pattern, feeding every measurement to a fresh filter; return its estimate."""
    steps = calibration_pattern() if steps is None else list(steps)
    params: RobotParams = config.params
    t0, counts = robot.start_state()
    filt = LocalizationFilter(start_pose, t0, config, counts=counts)
    elapsed = 0.0
    for step in steps:
        robot.command(step.vx, step.vy, step.wz)
        remaining = step.duration_s
        while remaining > 1e-9:
            dt = min(tick_s, remaining)
            robot.advance(dt)
            remaining -= dt
            elapsed += dt
            for m in robot.take():
                filt.add(m)
    robot.command(0.0, 0.0, 0.0)
    k = filt.radius_scale
    k_sigma = filt.radius_scale_sigma
    r = params.wheel_radius_m
    result = CalibrationResult(
        wheel_radius_m=tuple(float(r * v) for v in k),
        wheel_radius_sigma_m=tuple(float(r * v) for v in k_sigma),
        radius_scale=tuple(float(v) for v in k),
        radius_scale_sigma=tuple(float(v) for v in k_sigma),
        gyro_bias_rad_s=filt.gyro_bias_rad_s, gyro_bias_sigma_rad_s=filt.gyro_bias_sigma_rad_s,
        duration_s=elapsed, fiducials_used=filt.stats.fiducials_accepted)
    return result, filt


class SimulatedCalibrationRobot:
    """``CalibrationRobot`` over the plant simulator and its sensors (sim/sensors.py)."""

    def __init__(self, plant, sensors, params: RobotParams = DEFAULT_ROBOT):
        self.plant = plant
        self.sensors = sensors
        self.params = params

    def command(self, vx: float, vy: float, wz: float) -> None:
        self.plant.command(saturate_wheel_speeds(inverse_kinematics(vx, vy, wz, self.params),
                                                 params=self.params))

    def advance(self, duration_s: float) -> None:
        self.plant.step(duration_s)

    def take(self) -> list[Measurement]:
        return self.sensors.take()

    def start_state(self) -> tuple[float, tuple[float, float, float]]:
        return self.plant.time_s, tuple(float(c) for c in self.plant.encoder_counts())
