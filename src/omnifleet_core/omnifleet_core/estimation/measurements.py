"""What a robot senses, as plain timestamped data: the same types come from the simulator
(sim/sensors.py) and from hardware or ROS messages, and go into the localization filter.

Times are seconds on one clock (the robot's); frames follow REP-103/105.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union


@dataclass(frozen=True)
class EncoderSample:
    """Cumulative encoder counts of the three wheels at ``t_s`` [s] (ints on hardware)."""

    t_s: float
    counts: tuple[float, float, float]


@dataclass(frozen=True)
class GyroSample:
    """A z-axis gyro sample: the mean yaw rate [rad/s] over ``period_s`` [s] ending at ``t_s`` [s]
    (body frame, counter-clockwise positive), bias included."""

    t_s: float
    rate_rad_s: float
    period_s: float


@dataclass(frozen=True)
class FiducialSighting:
    """A floor code seen by the downward camera in the frame taken at ``t_s`` [s].

    ``col``, ``row`` identify the code (the grid cell it is printed in); ``x_m``, ``y_m`` [m] and
    ``theta_rad`` are the robot's pose (its centre, base_link) in the code's frame.
    ``t_available_s`` is when the sighting reached the robot's software (frame time + latency).
    """

    t_s: float
    col: int
    row: int
    x_m: float
    y_m: float
    theta_rad: float
    t_available_s: float | None = None


Measurement = Union[EncoderSample, GyroSample, FiducialSighting]
