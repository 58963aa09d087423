"""The latch: its capture envelope, and its simulation over a ``FleetPlant``.

The latch on robot_b engages robot_a's receptacle at contact only when robot_b arrives inside the
capture envelope: |lateral| and |longitudinal| error against the docked pose within 5 mm (along the
approach axis this means "within 5 mm of contact"), |heading| error within 1 deg and closing speed at
most 0.05 m/s. At contact outside the envelope the robots bump and separate: the simulated bump
pushes robot_b back ``bump_rebound_m`` along the approach axis (its encoders do not see the push).
Until robot_b has backed off more than ``separation_m`` (2 cm) after a bump, further contacts are the
same collision (robot_b still coming in before its controller reacts): pushed back again, not
counted again.

``SimulatedLatch`` checks contact after every plant step while the latch is armed; the contact time is
interpolated (the gap crosses zero between two steps), the closing speed is the gap's rate of change
over the step. On engagement the plant freezes the pair (``FleetPlant.couple``).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from omnifleet_core.docking.geometry import DockErrors, DockGeometry
from omnifleet_core.geometry import Pose2D
from omnifleet_core.sim.plant import FleetPlant


@dataclass(frozen=True)
class CaptureEnvelope:
    """What the latch tolerates at contact [m, rad, m/s]."""

    position_m: float = 0.005
    heading_rad: float = math.radians(1.0)
    closing_speed_mps: float = 0.05

    def miss_reason(self, errors: DockErrors, closing_speed_mps: float) -> str | None:
        """Why contact with these errors does not engage the latch, or None when it engages."""
        reasons = []
        if abs(errors.misalignment_m) > self.position_m:
            axis = 'longitudinal' if errors.mode == 0 else 'lateral'
            reasons.append(f'{axis} error {errors.misalignment_m * 1000:+.1f} mm '
                           f'(limit {self.position_m * 1000:.0f} mm)')
        if abs(errors.heading_rad) > self.heading_rad:
            reasons.append(f'heading error {math.degrees(errors.heading_rad):+.2f} deg '
                           f'(limit {math.degrees(self.heading_rad):.1f} deg)')
        if closing_speed_mps > self.closing_speed_mps:
            reasons.append(f'closing speed {closing_speed_mps:.3f} m/s '
                           f'(limit {self.closing_speed_mps:.2f} m/s)')
        return '; '.join(reasons) or None


class LatchEvent(enum.Enum):
    NONE = 'none'
    ENGAGED = 'engaged'
    BUMPED = 'bumped'


@dataclass(frozen=True)
class ContactRecord:
    """The true state at one contact (ground truth, for evaluation)."""

    t_s: float
    event: LatchEvent
    errors: DockErrors
    closing_speed_mps: float
    reason: str


class SimulatedLatch:
    """Robot ``b``'s latch toward robot ``a`` of a plant, for one dock mode."""

    def __init__(self, plant: FleetPlant, a: int, b: int, geometry: DockGeometry,
                 envelope: CaptureEnvelope = CaptureEnvelope(), bump_rebound_m: float = 0.01,
                 separation_m: float = 0.02):
        self.plant = plant
        self.a, self.b = a, b
        self.geometry = geometry
        self.envelope = envelope
        self.bump_rebound_m = bump_rebound_m
        self.separation_m = separation_m
        self._separated = True
        self.armed = False
        self.contacts: list[ContactRecord] = []
        self._last_gap: float | None = None
        self._last_t = plant.time_s

    @property
    def engaged(self) -> bool:
        c = self.plant.coupling_of(self.b)
        return c is not None and {c.a, c.b} == {self.a, self.b}

    @property
    def bumps(self) -> int:
        return sum(1 for c in self.contacts if c.event is LatchEvent.BUMPED)

    def arm(self) -> None:
        self.armed = True

    def release(self) -> None:
        """Open the latch: the pair is no longer rigid."""
        self.armed = False
        if self.engaged:
            self.plant.uncouple(self.b)
        self._last_gap = None

    def true_errors(self) -> DockErrors:
        return self.geometry.errors_from_poses(self.plant.true_pose(self.a), self.plant.true_pose(self.b))

    def update(self) -> LatchEvent:
        """Call after every plant step: detects contact and engages or bumps."""
        t = self.plant.time_s
        if self.engaged:
            return LatchEvent.NONE
        errors = self.true_errors()
        gap = errors.gap_m
        if gap > self.separation_m:
            self._separated = True
        last_gap, last_t = self._last_gap, self._last_t
        self._last_gap, self._last_t = gap, t
        if gap > 0 or last_gap is None:
            return LatchEvent.NONE
        speed = (last_gap - gap) / (t - last_t) if t > last_t else 0.0
        reason = self.envelope.miss_reason(errors, speed)
        if self.armed and reason is None:
            self.plant.couple(self.a, self.b)
            self.contacts.append(ContactRecord(t, LatchEvent.ENGAGED, errors, speed, ''))
            return LatchEvent.ENGAGED
        if not self.armed:
            reason = 'latch not armed'
        # Bump: robot_b is pushed back along the approach axis (in the map frame).
        ux, uy = self.geometry.outward
        pa = self.plant.true_pose(self.a)
        c, s = math.cos(pa.theta), math.sin(pa.theta)
        push = self.bump_rebound_m - gap
        self.plant.nudge(self.b, push * (c * ux - s * uy), push * (s * ux + c * uy))
        self._last_gap = None
        if not self._separated:
            return LatchEvent.NONE                    # the same collision, still going on
        self._separated = False
        self.contacts.append(ContactRecord(t, LatchEvent.BUMPED, errors, speed, reason))
        return LatchEvent.BUMPED


def relative_pose(plant: FleetPlant, a: int, b: int) -> Pose2D:
    """Robot b's true pose in robot a's frame (simulation only)."""
    return plant.true_pose(b).relative_to(plant.true_pose(a))
