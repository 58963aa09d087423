"""The whole docking procedure of two robots as one state machine, from the first check to undocked.

Stages (``Stage``) and what moves them on (each an event method; the node that runs it is plumbing:
it sends the goals and service calls the stage asks for and reports what came back):

  CHECKING      robot_b's sensors, both poses, robot_b's navigation and latch: ``checked``
                  -> STAGING, or FAILED (INVALID_GOAL for a missing sensor, ROBOT_UNRESPONSIVE)
                  before anything moves;
  STAGING       robot_b's own navigation to the staging pose (the coarse stage): ``staging_ended``
                  -> ARMING (arrived, or timed out settling within ``staging_near_m``), STAGING
                  again (its navigation stopped it on a stale or lagging pose: sent again once poses
                  are fresh, up to ``staging_retries`` times), or FAILED (STAGING_FAILED);
  ARMING        robot_b's latch armed: ``armed`` -> ALIGNING, or FAILED (LATCH_FAILED);
  ALIGNING      soft alignment on the relative-pose sensor and robot_b's odometry (the fine stage,
                  ``DockingSequence``), stepped by ``tick``: -> INTERLOCKING;
  INTERLOCKING  closing in until the latch switch closes: -> LATCHED; a bump or an overrun ->
  BACKING_OFF   back to the staging standoff on the sensor and retry (-> ALIGNING, INTERLOCKING);
                  after the sequence's ``max_retries`` -> FAILED (LATCH_FAILED); a silent sensor or
                  an alignment that does not converge -> FAILED (ALIGNMENT_FAILED);
  LATCHED       the pair is one robot; ``release`` -> UNDOCKING;
  UNDOCKING     the latch being opened: ``released`` -> SEPARATING, or LATCHED again if it did not
                  open;
  SEPARATING    robot_b moving away: ``separated`` -> UNDOCKED, or FAILED;
  UNDOCKED, FAILED, CANCELED: ends.
``cancel`` ends any stage before LATCHED (CANCELED); ``lost`` (robot_b's pose stale in the fine
stage) fails it with ROBOT_UNRESPONSIVE. ``transitions`` keeps every change with its reason.
Pure: no ROS, no clock of its own (the fine stage's time comes with each tick).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Sequence

from omnifleet_core.control.base import ControlCommand
from omnifleet_core.docking.sensor import RelativePoseReading
from omnifleet_core.docking.sequence import DockError, DockingSequence, DockState, SequenceStatus
from omnifleet_core.geometry import Pose2D


class Stage(enum.Enum):
    CHECKING = 'checking'
    STAGING = 'staging'
    ARMING = 'arming'
    ALIGNING = 'aligning'
    INTERLOCKING = 'interlocking'
    BACKING_OFF = 'backing_off'
    LATCHED = 'latched'
    UNDOCKING = 'undocking'
    SEPARATING = 'separating'
    UNDOCKED = 'undocked'
    FAILED = 'failed'
    CANCELED = 'canceled'


FINE = (Stage.ALIGNING, Stage.INTERLOCKING, Stage.BACKING_OFF)
ENDS = (Stage.UNDOCKED, Stage.FAILED, Stage.CANCELED)


@dataclass(frozen=True)
class Outcome:
    """How a dock (or an undock) ended: the Dock result's code and message."""

    code: DockError
    message: str


class DockProcedure:
    """robot_b docking to robot_a (``robot_b`` names it in the messages), then undocking."""

    def __init__(self, sequence: DockingSequence, robot_b: str = 'robot_b',
                 staging_near_m: float = 0.10, staging_retries: int = 3):
        self.sequence = sequence
        self.robot_b = robot_b
        self.staging_near_m = staging_near_m
        self.staging_retries = staging_retries
        self.staging_attempts = 0           # staging goals sent again after a stale pose
        self.stage = Stage.CHECKING
        self.outcome: Outcome | None = None
        self.transitions: list[tuple[Stage, Stage, str]] = []
        self.latch_armed = False            # the latch was armed (to be opened if the dock fails)

    @property
    def status(self) -> SequenceStatus:
        """The fine stage's last status (retries, estimated errors)."""
        return self.sequence.status

    @property
    def feedback_state(self) -> DockState:
        """The Dock feedback's state: the fine stage's own (STAGING while it servoes to the staging
        standoff on the sensor, ALIGNING, INTERLOCKING), STAGING before it, COUPLED once latched."""
        if self.stage in FINE:
            return self.sequence.status.state
        return DockState.COUPLED if self.stage is Stage.LATCHED else DockState.STAGING

    def _go(self, stage: Stage, why: str = '') -> None:
        if stage is not self.stage:
            self.transitions.append((self.stage, stage, why))
            self.stage = stage

    def _end(self, stage: Stage, code: DockError, message: str) -> Outcome:
        self.outcome = Outcome(code, message)
        self._go(stage, message)
        return self.outcome

    def _expect(self, *stages: Stage) -> bool:
        return self.stage in stages

    # Dock ----------------------------------------------------------------------------------------
    def checked(self, missing_sensor: str | None = None, unresponsive: str | None = None
                ) -> Outcome | None:
        """The checks before anything moves: the missing sensor's description, or why a robot or
        a server does not answer (None each when fine). None: staging starts."""
        if not self._expect(Stage.CHECKING):
            return self.outcome
        if missing_sensor:
            return self._end(Stage.FAILED, DockError.INVALID_GOAL,
                             f'{missing_sensor}: cannot dock; no robot was moved')
        if unresponsive:
            return self._end(Stage.FAILED, DockError.ROBOT_UNRESPONSIVE, unresponsive)
        self._go(Stage.STAGING, 'checked')
        return None

    def staging_ended(self, succeeded: bool, distance_m: float, timed_out: bool,
                      message: str = '', pose_stale: bool = False) -> Outcome | None:
        """robot_b's staging move ended (``distance_m`` from the staging pose then; ``pose_stale``:
        its navigation stopped it because its pose went stale or lagged). None: the latch is to be
        armed next, or (``stage`` still STAGING) the staging move is to be sent again once robot_b's
        pose is fresh: a machine that stalls for a second stops a robot, which is right, and the
        dock goes on late instead of failing."""
        if not self._expect(Stage.STAGING):
            return self.outcome
        if not succeeded and pose_stale and self.staging_attempts < self.staging_retries:
            self.staging_attempts += 1
            self.transitions.append((Stage.STAGING, Stage.STAGING,
                                     f'staging again ({self.staging_attempts} of '
                                     f'{self.staging_retries}): {message}'))
            return None
        if succeeded:
            self._go(Stage.ARMING, 'at staging')
        elif timed_out and distance_m <= self.staging_near_m:
            # Settling timed out close to staging: within the sensor's reach, the fine stage goes on.
            self._go(Stage.ARMING, f'staging timed out {distance_m * 1000:.0f} mm from staging; '
                                   f'the fine stage takes over')
        else:
            return self._end(Stage.FAILED, DockError.STAGING_FAILED,
                             f'{self.robot_b} did not reach its staging pose: {message}')
        return None

    def armed(self, ok: bool, message: str = '') -> Outcome | None:
        """The latch arming answered. None: the fine stage starts (ticks)."""
        if not self._expect(Stage.ARMING):
            return self.outcome
        if not ok:
            return self._end(Stage.FAILED, DockError.LATCH_FAILED, message)
        self.latch_armed = True
        self._go(Stage.ALIGNING, 'latch armed')
        return None

    def tick(self, t_s: float, odom_increment: Pose2D | None,
             readings: Sequence[RelativePoseReading], latch_engaged: bool) -> ControlCommand:
        """One control tick of the fine stage (``DockingSequence.update``): robot_b's twist (zero
        outside the fine stage and at its end)."""
        if self.stage not in FINE:
            return ControlCommand()
        cmd, status = self.sequence.update(t_s, odom_increment, readings, latch_engaged)
        if status.state is DockState.COUPLED:
            self.outcome = Outcome(DockError.NONE, '')
            self._go(Stage.LATCHED, 'latch engaged')
            return ControlCommand()
        if status.state is DockState.FAILED:
            self._end(Stage.FAILED, status.error_code, status.message)
            return ControlCommand()
        if status.state is DockState.INTERLOCKING:
            self._go(Stage.INTERLOCKING, 'aligned')
        elif status.state is DockState.STAGING and status.retry > 0:
            self._go(Stage.BACKING_OFF, status.misses[-1] if status.misses else 'retry')
        else:
            self._go(Stage.ALIGNING, 'back at the staging standoff'
                     if self.stage is Stage.BACKING_OFF else '')
        return cmd

    def cancel(self) -> Outcome | None:
        """Cancel a dock that has not latched (nothing once latched or ended)."""
        if self.stage in ENDS or self.stage in (Stage.LATCHED, Stage.UNDOCKING, Stage.SEPARATING):
            return self.outcome
        return self._end(Stage.CANCELED, DockError.CANCELED, 'canceled')

    def lost(self, message: str) -> Outcome | None:
        """robot_b's pose went stale during the fine stage."""
        if self.stage not in FINE:
            return self.outcome
        return self._end(Stage.FAILED, DockError.ROBOT_UNRESPONSIVE, message)

    # Undock --------------------------------------------------------------------------------------
    def release(self) -> bool:
        """Start undocking a latched pair; False when it is not latched."""
        if not self._expect(Stage.LATCHED):
            return False
        self._go(Stage.UNDOCKING, 'undock')
        return True

    def released(self, ok: bool, message: str = '') -> None:
        """The latch release answered: separating, or still latched."""
        if self._expect(Stage.UNDOCKING):
            self._go(Stage.SEPARATING if ok else Stage.LATCHED,
                     'latch open' if ok else f'the latch did not open: {message}')

    def separated(self, ok: bool, message: str = '') -> None:
        if self._expect(Stage.SEPARATING):
            if ok:
                self._go(Stage.UNDOCKED, 'separated')
            else:
                self._end(Stage.FAILED, DockError.UNKNOWN,
                          f'released, but {self.robot_b} did not separate: {message}')
