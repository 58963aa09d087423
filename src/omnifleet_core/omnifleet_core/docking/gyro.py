"""A latched pair's heading rate from robot_a's z gyro, its bias estimated while the robot stands.

Why: the pair's body (robot_b's offset in robot_a's frame) is estimated at latch from the relative-
pose sensor (0.2 deg heading noise per reading); the latch freezes the true offset, which differs by
about 0.1 deg. Wheel speeds that are rigid for the estimate fight on the truth, the wheels slip, and
the pair turns (about 0.035 deg/s at 0.2 m/s) while its six encoders, which turn as commanded, show
no rotation: the six-wheel odometry cannot see it. The gyro, fixed to robot_a's body, senses the
pair's true yaw rate plus a bias.

``GyroBias`` is a one-state Kalman filter of that bias: the bias follows a random walk
(``bias_random_walk_rad_s_sqrt_s``); whenever the robot stands (its wheels did not turn over the
interval, so its true rate is 0) the gyro's mean over the interval measures it, with the white
noise's variance ``noise_density^2 / period``. robot_a stands through the whole dock (staging, soft
alignment, latch), and the pair between its goals, so the bias is known when a carry starts; during
a carry it is predicted (held) and its variance grows. ``rotation`` returns the bias-corrected
rotation over a gyro interval (0 while standing: a zero-velocity update).

The heading error this leaves over a carry of duration T after a standstill (1 sigma):
  sqrt(sigma_b^2 T^2 + N^2 T + K^2 T^3 / 3)
with sigma_b the bias estimate's standard deviation at the start, N the noise density and K the
bias random walk (``heading_sigma_rad``); the realistic profile's gyro after 20 s of standing gives
about 0.8 deg for a 40 s carry, almost all from the random walk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class GyroConfig:
    """The z gyro's noise model (defaults: the nominal robot's MPU-6050 class gyro, the localization
    filter's figures) and the bias prior at power-up (+-0.5 deg/s turn-on bias)."""

    noise_density_rad_s_sqrt_hz: float = 8.7266e-5
    bias_random_walk_rad_s_sqrt_s: float = 1.0e-4
    bias_sigma_rad_s: float = 0.01
    # A gap between two gyro messages longer than this is not integrated (the gyro was silent) [s].
    max_period_s: float = 0.25

    def __post_init__(self) -> None:
        for name in ('noise_density_rad_s_sqrt_hz', 'bias_random_walk_rad_s_sqrt_s',
                     'bias_sigma_rad_s', 'max_period_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'GyroConfig.{name} must be a finite number > 0, got {value!r}')


class GyroBias:
    """The bias of one z gyro, estimated at standstill, and bias-corrected rotations."""

    def __init__(self, config: GyroConfig = GyroConfig()):
        self.config = config
        self.bias_rad_s = 0.0
        self.variance = config.bias_sigma_rad_s ** 2
        self.standing_s = 0.0          # total standstill time measured [s]

    @property
    def sigma_rad_s(self) -> float:
        return math.sqrt(self.variance)

    def rotation(self, rate_rad_s: float, period_s: float, standing: bool) -> float:
        """One gyro interval: its mean rate [rad/s] over ``period_s`` [s]; ``standing``: the robot's
        wheels did not turn in it. Returns the rotation [rad] over the interval, bias-corrected
        (0 when standing or when the interval is not usable)."""
        c = self.config
        if not (math.isfinite(rate_rad_s) and math.isfinite(period_s)) or not \
                0 < period_s <= c.max_period_s:
            return 0.0
        self.variance += c.bias_random_walk_rad_s_sqrt_s ** 2 * period_s
        if standing:
            r = c.noise_density_rad_s_sqrt_hz ** 2 / period_s
            gain = self.variance / (self.variance + r)
            self.bias_rad_s += gain * (rate_rad_s - self.bias_rad_s)
            self.variance *= 1.0 - gain
            self.standing_s += period_s
            return 0.0
        return (rate_rad_s - self.bias_rad_s) * period_s

    def heading_sigma_rad(self, duration_s: float) -> float:
        """The 1-sigma heading error of integrating this gyro for ``duration_s`` from now on,
        without standing (the bias held at its present estimate)."""
        c, t = self.config, max(0.0, duration_s)
        return math.sqrt(self.variance * t ** 2 + c.noise_density_rad_s_sqrt_hz ** 2 * t
                         + c.bias_random_walk_rad_s_sqrt_s ** 2 * t ** 3 / 3.0)


class Standstill:
    """Whether a robot (or a pair) stands: none of its wheel angles changed for ``hold_s`` [s] (a
    wheel creeping below one encoder count per reading does not pass for standing)."""

    def __init__(self, hold_s: float = 0.5):
        if not (math.isfinite(hold_s) and hold_s >= 0):
            raise ValueError(f'Standstill: hold_s must be >= 0, got {hold_s!r}')
        self.hold_s = hold_s
        self._angles: np.ndarray | None = None
        self._changed_s = -math.inf

    def update(self, t_s: float, wheel_angles: Sequence[float]) -> bool:
        angles = np.asarray(wheel_angles, dtype=float)
        if self._angles is None or angles.shape != self._angles.shape \
                or not np.array_equal(angles, self._angles):
            self._changed_s = t_s
            self._angles = angles
        return t_s - self._changed_s >= self.hold_s
