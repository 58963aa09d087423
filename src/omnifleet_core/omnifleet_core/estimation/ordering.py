"""Putting a robot's measurements from separate streams (ROS topics) back into filter order.

Encoder readings, gyro rates and fiducial sightings arrive on separate topics, in any order. The
filter wants a gyro interval before the encoder reading that closes it, so that both describe the
same motion: ``MeasurementOrderer`` holds each encoder reading until a gyro message with a time at
or after it has arrived, or until it is ``gyro_wait_s`` older than the newest message (a lost or
late gyro message); before the first gyro message nothing waits (a robot without a gyro). Gyro messages carry a rate [rad/s] taken as the mean since the previous gyro message.
Sightings pass straight through (the filter applies them at their own, earlier, time).
"""
from __future__ import annotations

import math

from omnifleet_core.estimation.measurements import (EncoderSample, FiducialSighting, GyroSample,
                                                    Measurement)


class MeasurementOrderer:
    """Collects messages with ``add_*``; ``ready()`` hands out what the filter can take, in order."""

    def __init__(self, gyro_wait_s: float = 0.2):
        if not (math.isfinite(gyro_wait_s) and gyro_wait_s >= 0):
            raise ValueError(f'gyro_wait_s must be finite and >= 0, got {gyro_wait_s}')
        self.gyro_wait_s = gyro_wait_s
        self._pending: list[EncoderSample] = []
        self._out: list[Measurement] = []
        self._last_gyro_t: float | None = None
        self._newest = -math.inf

    def add_encoders(self, t_s: float, counts: tuple[float, float, float]) -> None:
        self._pending.append(EncoderSample(t_s, tuple(float(c) for c in counts)))
        self._newest = max(self._newest, t_s)
        self._release()

    def add_gyro(self, t_s: float, rate_rad_s: float) -> None:
        """A gyro rate message at ``t_s``: the mean rate since the previous one (the first message
        only starts the clock)."""
        if self._last_gyro_t is not None and t_s > self._last_gyro_t and math.isfinite(rate_rad_s):
            self._out.append(GyroSample(t_s, rate_rad_s, t_s - self._last_gyro_t))
        if self._last_gyro_t is None or t_s > self._last_gyro_t:
            self._last_gyro_t = t_s
        self._newest = max(self._newest, t_s)
        self._release()

    def add_fiducial(self, sighting: FiducialSighting) -> None:
        self._out.append(sighting)

    def ready(self) -> list[Measurement]:
        out, self._out = self._out, []
        return out

    def _release(self) -> None:
        if self._last_gyro_t is None:          # no gyro (yet): nothing to wait for
            self._out += self._pending
            self._pending = []
            return
        while self._pending:
            sample = self._pending[0]
            if sample.t_s > self._last_gyro_t + 1e-6 and self._newest - sample.t_s < self.gyro_wait_s:
                break
            self._out.append(self._pending.pop(0))


def counts_from_wheel_angles(angles_rad, counts_per_rev: int) -> tuple[float, float, float]:
    """Cumulative encoder counts from the wheel angles [rad] of a JointState (whole counts when the
    angles are whole counts up to rounding)."""
    scale = counts_per_rev / (2.0 * math.pi)
    counts = [a * scale for a in angles_rad]
    return tuple(float(round(c)) if abs(c - round(c)) < 1e-6 else float(c) for c in counts)
