"""Taking about one reading per period out of a faster stream of timestamped readings.

The localization publishes a fused pose for some of its wheel readings only (``pose_rate_hz``): the
readings come at the bridge's rate (50 Hz), with jitter in their stamps, and the pose's readers need
fewer. :class:`RateDivider` picks one reading per ``1 / rate_hz`` of their time on average; a reading
up to a quarter period before the next one is due counts, so that jitter does not skip one (50 Hz
readings 20 +- 5 ms apart give 25 Hz, each taken reading at most one reading after it was due), and
after a gap longer than a period it starts over from the reading that ends it.
"""
from __future__ import annotations

import math


class RateDivider:
    """``due(t)`` for readings at non-decreasing times ``t`` [s]: whether this one is taken."""

    def __init__(self, rate_hz: float):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f'rate_hz: must be a finite number > 0, got {rate_hz!r}')
        self.period_s = 1.0 / rate_hz
        self._next = -math.inf

    def due(self, t_s: float) -> bool:
        period = self.period_s
        if t_s < self._next - 0.25 * period:
            return False
        self._next = self._next + period if t_s < self._next + period else t_s + period
        return True
