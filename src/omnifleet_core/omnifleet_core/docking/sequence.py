"""The docking sequence of robot_b toward a standing robot_a: a retry state machine.

States (the Dock action's feedback states, plus the two ends):
  STAGING       servo to the staging pose (``staging_standoff_m`` before contact) on the relative-pose
                estimate, until within ``staging_tolerance_m`` / ``staging_heading_tolerance_rad``;
  ALIGNING      hold the staging distance and remove the misalignment and the heading error, until
                within ``align_tolerance_m`` / ``align_heading_tolerance_rad`` for ``settle_ticks``
                control ticks;
  INTERLOCKING  close in at the closing speed, still correcting, until the latch engages;
  COUPLED       latched: done, success;
  FAILED        with an error code (the Dock action's result codes) and a reason.
A bump (docking/bump.py: the relative-pose sensor sees robot_b sprung back from contact, which its
odometry did not see; the latch switch stayed open) or an interlocking phase that overruns (its
time, and beyond it no progress: SequenceConfig.interlock_*) backs robot_b off to staging (STAGING
again, retry + 1); after ``max_retries`` retries the sequence fails with LATCH_FAILED and the last miss's reason. No reading for ``sensor_timeout_s`` fails it with
ALIGNMENT_FAILED, as does an alignment that does not converge within ``align_timeout_s``.

The sequence is pure: each control tick gives it the time, robot_b's odometry increment, the sensor
readings that arrived and the latch switch; it returns robot_b's body twist. It reads nothing a
robot does not sense (no simulator state).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Sequence

from omnifleet_core.control.base import ControlCommand
from omnifleet_core.docking.alignment import AlignerConfig, FineAligner, RelativePoseFilter
from omnifleet_core.docking.bump import BumpConfig, BumpDetector
from omnifleet_core.docking.geometry import DockErrors, DockGeometry
from omnifleet_core.docking.sensor import RelativePoseReading
from omnifleet_core.geometry import Pose2D
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


class DockState(enum.IntEnum):
    """The Dock action feedback's STATE_* values, plus the ends (not sent as feedback)."""

    STAGING = 0
    ALIGNING = 1
    INTERLOCKING = 2
    COUPLED = 3
    FAILED = 100


class DockError(enum.IntEnum):
    """The Dock action result's error codes."""

    NONE = 0
    UNKNOWN = 1
    INVALID_GOAL = 2
    STAGING_FAILED = 3
    ALIGNMENT_FAILED = 4
    LATCH_FAILED = 5
    ROBOT_UNRESPONSIVE = 6
    CANCELED = 7


@dataclass(frozen=True)
class SequenceConfig:
    max_retries: int = 3
    staging_tolerance_m: float = 0.005
    staging_heading_tolerance_rad: float = math.radians(1.0)
    align_tolerance_m: float = 0.001
    align_heading_tolerance_rad: float = math.radians(0.25)
    settle_ticks: int = 3
    sensor_timeout_s: float = 1.0
    align_timeout_s: float = 30.0
    # The interlocking phase may last this much longer than the standoff at the closing speed [s],
    # and beyond that for as long as the estimated gap keeps shrinking (by interlock_progress_m
    # within interlock_stall_s: a loaded computer's robot closes in slower than commanded), up to
    # interlock_limit_factor times that.
    interlock_margin_s: float = 4.0
    interlock_progress_m: float = 0.005
    interlock_stall_s: float = 2.0
    interlock_limit_factor: float = 3.0
    # Fault injection (tests): the first ``miss_attempts`` attempts aim this far off across the axis.
    miss_attempts: int = 0
    miss_offset_m: float = 0.010

    def __post_init__(self) -> None:
        if self.max_retries < 0 or self.settle_ticks < 1 or self.miss_attempts < 0:
            raise ValueError('SequenceConfig: max_retries and miss_attempts must be >= 0, '
                             'settle_ticks >= 1')
        for name in ('staging_tolerance_m', 'staging_heading_tolerance_rad', 'align_tolerance_m',
                     'align_heading_tolerance_rad', 'sensor_timeout_s', 'align_timeout_s',
                     'interlock_margin_s', 'interlock_progress_m', 'interlock_stall_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'SequenceConfig.{name} must be a finite number > 0, got {value!r}')
        if not (math.isfinite(self.interlock_limit_factor) and self.interlock_limit_factor >= 1):
            raise ValueError('SequenceConfig.interlock_limit_factor must be a finite number >= 1, '
                             f'got {self.interlock_limit_factor!r}')


@dataclass
class SequenceStatus:
    state: DockState
    retry: int
    errors: DockErrors | None           # estimated, against the docked pose
    error_code: DockError = DockError.NONE
    message: str = ''
    done: bool = False
    misses: list[str] = field(default_factory=list)


class DockingSequence:
    """robot_b's docking from a pose near staging (within the sensor's range) to latched."""

    def __init__(self, geometry: DockGeometry, config: SequenceConfig = SequenceConfig(),
                 aligner: AlignerConfig = AlignerConfig(), params: RobotParams = DEFAULT_ROBOT,
                 filter_gain: float = 0.25, bump: BumpConfig = BumpConfig()):
        self.geometry = geometry
        self.config = config
        self.aligner = FineAligner(geometry, aligner, params)
        self.filter = RelativePoseFilter(filter_gain)
        self.bump = BumpDetector(geometry, bump)
        self.state = DockState.STAGING
        self.retry = 0
        self.misses: list[str] = []
        self._t_start: float | None = None
        self._phase_start = 0.0
        self._settled = 0
        self._closest_gap = math.inf     # interlocking: the smallest estimated gap so far [m]
        self._closer_at = 0.0            # and when it last shrank by interlock_progress_m [s]
        self.status = SequenceStatus(DockState.STAGING, 0, None)

    @property
    def estimate(self) -> Pose2D | None:
        return self.filter.pose

    def _bias(self) -> float:
        c = self.config
        return c.miss_offset_m if self.retry < c.miss_attempts else 0.0

    def _enter(self, state: DockState, t_s: float) -> None:
        self.state = state
        self._phase_start = t_s
        self._settled = 0
        self._closest_gap, self._closer_at = math.inf, t_s

    def _interlock_overrun(self, t_s: float, gap_m: float) -> str:
        """'' while the interlocking phase may go on; else why it overran."""
        c = self.config
        if gap_m <= self._closest_gap - c.interlock_progress_m or not math.isfinite(self._closest_gap):
            self._closest_gap, self._closer_at = gap_m, t_s
        limit = self.geometry.staging_standoff_m / self.aligner.config.closing_speed_mps \
            + c.interlock_margin_s
        spent = t_s - self._phase_start
        if spent <= limit:
            return ''
        if spent > c.interlock_limit_factor * limit:
            return f'no latch after {spent:.1f} s of closing in (estimated gap {gap_m * 1000:.1f} mm)'
        if t_s - self._closer_at > c.interlock_stall_s:
            return (f'no latch after {spent:.1f} s of closing in (estimated gap {gap_m * 1000:.1f} '
                    f'mm, not {c.interlock_progress_m * 1000:.0f} mm closer in the last '
                    f'{c.interlock_stall_s:.0f} s)')
        return ''

    def _fail(self, code: DockError, message: str) -> tuple[ControlCommand, SequenceStatus]:
        self.state = DockState.FAILED
        errors = self.aligner.errors(self.filter.pose) if self.filter.pose is not None else None
        self.status = SequenceStatus(DockState.FAILED, self.retry, errors, code, message, True,
                                     list(self.misses))
        return ControlCommand(), self.status

    def _miss(self, reason: str, t_s: float) -> tuple[ControlCommand, SequenceStatus] | None:
        self.misses.append(reason)
        if self.retry >= self.config.max_retries:
            return self._fail(DockError.LATCH_FAILED,
                              f'latch missed {len(self.misses)} times (retry limit '
                              f'{self.config.max_retries}); last miss: {reason}')
        self.retry += 1
        self._enter(DockState.STAGING, t_s)
        return None

    @property
    def bumps(self) -> int:
        """The bumps detected so far."""
        return self.bump.bumps

    def update(self, t_s: float, odom_increment: Pose2D | None,
               readings: Sequence[RelativePoseReading], latch_engaged: bool
               ) -> tuple[ControlCommand, SequenceStatus]:
        """One control tick at time ``t_s`` [s]: robot_b's odometry pose change since the last tick
        (its own frame), the sensor readings that arrived (robot_b's pose in robot_a's frame, carried
        to now by its odometry), the latch switch."""
        if self.state in (DockState.COUPLED, DockState.FAILED):
            return ControlCommand(), self.status
        c = self.config
        if self._t_start is None:
            self._t_start = t_s
            self._phase_start = t_s
        if odom_increment is not None:
            self.filter.predict(odom_increment)
        bump = None
        for r in readings:
            if self.state is DockState.INTERLOCKING and self.filter.pose is not None and bump is None:
                bump = self.bump.check(self.filter.pose, r.pose)
                if bump is not None:
                    self.filter.reset()         # the pose jumped: start again from the readings
            self.filter.correct(r)
        est = self.filter.pose
        if latch_engaged:
            self.state = DockState.COUPLED
            self.status = SequenceStatus(DockState.COUPLED, self.retry,
                                         self.aligner.errors(est) if est is not None else None,
                                         done=True, misses=list(self.misses))
            return ControlCommand(), self.status
        if bump is not None:
            failed = self._miss(f'bumped without latching: {bump.reason}', t_s)
            if failed:
                return failed
        last = self.filter.last_reading_s
        if t_s - max(last, self._t_start) > c.sensor_timeout_s:
            return self._fail(DockError.ALIGNMENT_FAILED,
                              f'relative-pose sensor: no reading for {c.sensor_timeout_s:.1f} s '
                              f'(is robot_b within the sensor\'s range of robot_a, facing it?)')
        if est is None:
            self.status = SequenceStatus(self.state, self.retry, None)
            return ControlCommand(), self.status
        errors = self.aligner.errors(est)
        staging = self.geometry.staging_offset
        bias = self._bias()
        if self.state is DockState.STAGING:
            gap_error = errors.gap_m - self.geometry.staging_standoff_m
            if (math.hypot(gap_error, errors.misalignment_m - bias) <= c.staging_tolerance_m
                    and abs(errors.heading_rad) <= c.staging_heading_tolerance_rad):
                self._enter(DockState.ALIGNING, t_s)
            elif t_s - self._phase_start > c.align_timeout_s:
                return self._fail(DockError.STAGING_FAILED,
                                  f'staging pose not reached in {c.align_timeout_s:.0f} s '
                                  f'(gap {errors.gap_m * 1000:.1f} mm, misalignment '
                                  f'{errors.misalignment_m * 1000:.1f} mm)')
        if self.state is DockState.ALIGNING:
            if (abs(errors.misalignment_m - bias) <= c.align_tolerance_m
                    and abs(errors.heading_rad) <= c.align_heading_tolerance_rad):
                self._settled += 1
            else:
                self._settled = 0
            if self._settled >= c.settle_ticks:
                self._enter(DockState.INTERLOCKING, t_s)
            elif t_s - self._phase_start > c.align_timeout_s:
                return self._fail(DockError.ALIGNMENT_FAILED,
                                  f'alignment did not converge in {c.align_timeout_s:.0f} s '
                                  f'(misalignment {errors.misalignment_m * 1000:.1f} mm, heading '
                                  f'{math.degrees(errors.heading_rad):.2f} deg)')
        if self.state is DockState.INTERLOCKING:
            overrun = self._interlock_overrun(t_s, errors.gap_m)
            if overrun:
                failed = self._miss(overrun, t_s)
                if failed:
                    return failed
        if self.state is DockState.INTERLOCKING:
            cmd = self.aligner.close(est, bias)
        else:
            cmd = self.aligner.servo(est, staging, bias)
        self.status = SequenceStatus(self.state, self.retry, errors, misses=list(self.misses))
        return cmd, self.status
