"""The robot's constants (seed report, chapters 3 and 4), in SI units.

Three omni wheels 120 degrees apart, 58 mm diameter, DC gear motors of 110 rpm no-load, quadrature
encoders of 990 pulses per revolution decoded on both edges of both channels (x4).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class RobotParams:
    """Geometry and drive limits of one kiwi-drive robot."""

    wheel_radius_m: float = 0.029
    # Centre-to-wheel distance; not given in the report, so a parameter.
    wheel_base_m: float = 0.10
    no_load_speed_rad_s: float = 110.0 * RPM_TO_RAD_S
    # Commands are saturated at this fraction of the no-load speed, keeping headroom for the wheel PID.
    speed_margin: float = 0.85
    encoder_ppr: int = 990
    encoder_edges: int = 4
    control_period_s: float = 0.05
    # Radius of the robot's round footprint, for collision checks and planning clearance.
    footprint_radius_m: float = 0.15
    # The wheel drive the host sees through the firmware's wheel-speed PID: a first-order lag [s] and a
    # dead zone (fraction of the no-load speed), the closed loop on the nominal motor identified by
    # bench/drive_identification.py (section drive_identification of bench/RESULTS.md). The tracker
    # compensates these on hardware; the simulator's open-loop noise profiles have their own.
    drive_lag_s: float = 0.045
    drive_dead_zone: float = 0.0

    def __post_init__(self) -> None:
        for name in ('wheel_radius_m', 'wheel_base_m', 'no_load_speed_rad_s', 'control_period_s',
                     'footprint_radius_m'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'RobotParams.{name} must be a positive finite number, got {value!r}')
        if not (math.isfinite(self.drive_lag_s) and 0 <= self.drive_lag_s < 1):
            raise ValueError(f'RobotParams.drive_lag_s must be in [0, 1) s, got {self.drive_lag_s!r}')
        if not (math.isfinite(self.drive_dead_zone) and 0 <= self.drive_dead_zone < 1):
            raise ValueError(f'RobotParams.drive_dead_zone must be in [0, 1), got {self.drive_dead_zone!r}')
        if not 0 < self.speed_margin <= 1:
            raise ValueError(f'RobotParams.speed_margin must be in (0, 1], got {self.speed_margin!r}')

    @property
    def counts_per_rev(self) -> int:
        """Encoder counts per wheel revolution (990 PPR x 4 edges = 3960)."""
        return self.encoder_ppr * self.encoder_edges

    @property
    def max_wheel_speed_rad_s(self) -> float:
        """The commanded wheel-speed limit [rad/s]: 0.85 x 110 rpm = 9.79 rad/s by default."""
        return self.speed_margin * self.no_load_speed_rad_s

    @property
    def max_linear_speed_m_s(self) -> float:
        """The highest translation speed reachable in every direction without saturation [m/s].

        The worst direction is along a wheel's drive axis, where that wheel alone carries the speed.
        """
        return self.max_wheel_speed_rad_s * self.wheel_radius_m


DEFAULT_ROBOT = RobotParams()
