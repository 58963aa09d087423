"""Bump detection from what robot_b senses: its relative-pose sensor against its own odometry.

A latch that meets robot_a's receptacle outside the capture envelope does not engage: the robots
bump and robot_b springs back (the simulated latch pushes it ``bump_rebound_m``, 1 cm, back along
the approach axis). Its wheels do not turn for that push, so its odometry does not see it; its
relative-pose sensor does. The detector compares each sensor reading with robot_b's estimated pose
carried forward by its odometry (the filter's prediction, before the reading corrects it): a
reading whose gap to the docked pose is larger than the prediction's by more than ``jump_m`` while
closing in is a bump. (The sensor's noise is 1 mm; the rebound 10 mm or more.) One bump is counted
per contact: after a detection the next needs the estimated gap to have opened beyond
``separation_m`` first, as the latch counts them. Nothing here reads simulator state.
"""
from __future__ import annotations

from dataclasses import dataclass

from omnifleet_core.docking.geometry import DockErrors, DockGeometry
from omnifleet_core.docking.latch import CaptureEnvelope
from omnifleet_core.geometry import Pose2D


@dataclass(frozen=True)
class BumpConfig:
    jump_m: float = 0.007          # a reading this much farther out than predicted is a rebound
    near_contact_m: float = 0.03   # only while the predicted gap is within this of contact
    separation_m: float = 0.02     # the next bump counts once the gap opened this far again

    def __post_init__(self) -> None:
        for name in ('jump_m', 'near_contact_m', 'separation_m'):
            if not getattr(self, name) > 0:
                raise ValueError(f'BumpConfig.{name} must be > 0, got {getattr(self, name)!r}')


@dataclass(frozen=True)
class Bump:
    """A detected bump: how far the sensor saw robot_b pushed back [m], and the estimated errors
    against the docked pose just before it (what robot_b believed at contact)."""

    jump_m: float
    errors: DockErrors
    reason: str


class BumpDetector:
    def __init__(self, geometry: DockGeometry, config: BumpConfig = BumpConfig(),
                 envelope: CaptureEnvelope = CaptureEnvelope()):
        self.geometry = geometry
        self.config = config
        self.envelope = envelope
        self.bumps = 0
        self._separated = True

    def check(self, predicted: Pose2D, reading: Pose2D) -> Bump | None:
        """One reading (robot_b's pose in robot_a's frame) against the prediction for its time."""
        c = self.config
        before = self.geometry.errors(predicted)
        after = self.geometry.errors(reading)
        if after.gap_m > c.separation_m:
            self._separated = True
        jump = after.gap_m - before.gap_m
        if jump <= c.jump_m or before.gap_m > c.near_contact_m or not self._separated:
            return None
        self._separated = False
        self.bumps += 1
        why = self.envelope.miss_reason(before, 0.0) or 'inside the capture envelope'
        return Bump(jump, before, f'the relative-pose sensor saw robot_b pushed back '
                                  f'{jump * 1000:.1f} mm at contact; estimated {why}')
