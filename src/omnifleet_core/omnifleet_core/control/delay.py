"""The control loop's round trip, estimated from the age of the poses it steers by.

A navigate server sees how old each pose is when it steers by it (the reading's stamp against its
own clock: the bridge's serial link, DDS and its own queue, all on the robot's computer). The way back,
from the command it publishes to the wheels acting on it, goes through the same processes on the
same loaded machine and is not seen; it is taken to be as long. So the round trip is twice the
age, held at its peak (one late pose means the next may be late too) and let down by half every
``half_life_s``. Controllers soften their feedback on it (``WaypointController.loop_delay_s``).
An age beyond ``max_age_s`` is no delay but a stamp that says nothing of it (unset: 0, or another
clock): it is counted in ``ignored`` and left out (the pose's arrival time still guards its age).
"""
from __future__ import annotations

import math


class LoopDelay:
    """Peak-held round-trip estimate [s] from pose ages [s], on a monotonic clock [s]."""

    def __init__(self, half_life_s: float = 1.0, max_age_s: float = 5.0):
        for name, value in (('half_life_s', half_life_s), ('max_age_s', max_age_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        self.half_life_s = half_life_s
        self.max_age_s = max_age_s
        self.value_s = 0.0
        self.ignored = 0              # ages beyond max_age_s left out
        self._at_s = math.nan

    def update(self, age_s: float, now_s: float) -> float:
        """Take the age of the pose steered by at ``now_s``; the round trip now. A non-finite age
        (no stamp) leaves the estimate decaying; a negative one (clocks a little apart) counts 0."""
        if math.isfinite(self._at_s) and now_s > self._at_s:
            self.value_s *= 0.5 ** ((now_s - self._at_s) / self.half_life_s)
        self._at_s = now_s
        if math.isfinite(age_s) and age_s > self.max_age_s:
            self.ignored += 1
        elif math.isfinite(age_s):
            self.value_s = max(self.value_s, 2.0 * max(0.0, age_s))
        return self.value_s
