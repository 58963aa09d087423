"""The docking procedure's state machine (docking/procedure.py): each transition, retries exhausted,
sensor loss, cancel, undock. robot_b is a point moving exactly as commanded in robot_a's frame, its
relative-pose sensor noise-free, its latch a flag the test sets."""
from __future__ import annotations

import pytest

from omnifleet_core.docking import DockError, DockGeometry, DockingSequence, DockMode, DockState
from omnifleet_core.docking.procedure import DockProcedure, Stage
from omnifleet_core.docking.sensor import RelativePoseReading
from omnifleet_core.docking.sequence import SequenceConfig
from omnifleet_core.geometry import Pose2D, integrate_body_displacement

DT = 0.05


class Bench:
    """A procedure past its checks, staging and arming, and robot_b at the staging pose."""

    def __init__(self, config: SequenceConfig = SequenceConfig(), arm: bool = True):
        self.geometry = DockGeometry(DockMode.LATERAL)
        self.proc = DockProcedure(DockingSequence(self.geometry, config), 'robot2')
        self.pose = self.geometry.staging_offset            # robot_b in robot_a's frame
        self.t = 0.0
        if arm:
            assert self.proc.checked() is None and self.proc.stage is Stage.STAGING
            assert self.proc.staging_ended(True, 0.0, False) is None
            assert self.proc.stage is Stage.ARMING
            assert self.proc.armed(True) is None and self.proc.stage is Stage.ALIGNING
            assert self.proc.latch_armed

    def step(self, engaged: bool = False, sensor: bool = True):
        readings = [RelativePoseReading(self.t, self.pose)] if sensor else []
        cmd = self.proc.tick(self.t, Pose2D(), readings, engaged)
        before = self.pose
        self.pose = integrate_body_displacement(self.pose, cmd.vx * DT, cmd.vy * DT, cmd.wz * DT)
        self.t += DT
        return cmd, before

    def run_until(self, stage: Stage, limit_s: float = 60.0, **kwargs):
        while self.proc.stage is not stage:
            assert self.t < limit_s, (self.proc.stage, self.proc.transitions[-3:])
            self.step(**kwargs)


def stages(proc: DockProcedure) -> list[Stage]:
    return [proc.transitions[0][0]] + [to for _frm, to, _why in proc.transitions]


def test_a_dock_goes_through_every_stage_to_latched_then_undocks():
    b = Bench()
    b.run_until(Stage.INTERLOCKING)
    assert b.proc.feedback_state is DockState.INTERLOCKING
    # Closing in: until the latch switch closes (the gap shrinks while interlocking).
    gap = b.geometry.errors(b.pose).gap_m
    for _ in range(10):
        b.step()
    assert b.geometry.errors(b.pose).gap_m < gap
    cmd, _ = b.step(engaged=True)
    assert b.proc.stage is Stage.LATCHED and b.proc.outcome.code is DockError.NONE
    assert (cmd.vx, cmd.vy, cmd.wz) == (0.0, 0.0, 0.0)
    assert stages(b.proc) == [Stage.CHECKING, Stage.STAGING, Stage.ARMING, Stage.ALIGNING,
                              Stage.INTERLOCKING, Stage.LATCHED]
    # Latched: cancel does nothing; undock releases, separates, ends.
    assert b.proc.cancel().code is DockError.NONE and b.proc.stage is Stage.LATCHED
    assert b.proc.release() and b.proc.stage is Stage.UNDOCKING
    b.proc.released(False, 'latch stuck')
    assert b.proc.stage is Stage.LATCHED                   # did not open: still one robot
    assert b.proc.release()
    b.proc.released(True)
    assert b.proc.stage is Stage.SEPARATING
    b.proc.separated(True)
    assert b.proc.stage is Stage.UNDOCKED
    assert not b.proc.release()


def test_checks_fail_before_anything_moves():
    for missing, unresponsive, code in (('robot2 has no latch sensor', None, DockError.INVALID_GOAL),
                                        (None, 'no pose of robot1', DockError.ROBOT_UNRESPONSIVE)):
        p = DockProcedure(DockingSequence(DockGeometry(DockMode.LATERAL)), 'robot2')
        out = p.checked(missing, unresponsive)
        assert p.stage is Stage.FAILED and out.code is code and not p.latch_armed
        assert 'no robot was moved' in out.message or out.message == unresponsive


def test_staging_that_ends_near_goes_on_far_fails_and_arming_can_fail():
    near = Bench(arm=False)
    near.proc.checked()
    assert near.proc.staging_ended(False, 0.04, timed_out=True) is None
    assert near.proc.stage is Stage.ARMING and 'fine stage takes over' in near.proc.transitions[-1][2]
    out = near.proc.armed(False, 'latch actuator fault')
    assert near.proc.stage is Stage.FAILED and out.code is DockError.LATCH_FAILED
    far = Bench(arm=False)
    far.proc.checked()
    out = far.proc.staging_ended(False, 0.30, timed_out=True, message='timeout')
    assert far.proc.stage is Stage.FAILED and out.code is DockError.STAGING_FAILED
    assert out.message == 'robot2 did not reach its staging pose: timeout'
    # An event of another stage changes nothing.
    assert far.proc.armed(True) is out and far.proc.stage is Stage.FAILED


def test_staging_stopped_on_a_stale_pose_is_sent_again_up_to_its_limit():
    bench = Bench(arm=False)
    bench.proc.checked()
    stale = 'the pose was 1.28 s behind the odometry for 2.02 s (limit 0.5 s): robot stopped'
    for k in range(1, 4):
        assert bench.proc.staging_ended(False, 0.4, False, stale, pose_stale=True) is None
        assert bench.proc.stage is Stage.STAGING and bench.proc.staging_attempts == k
        assert bench.proc.transitions[-1][2] == f'staging again ({k} of 3): {stale}'
    # a fourth stale stop ends it, with the reason
    out = bench.proc.staging_ended(False, 0.4, False, stale, pose_stale=True)
    assert bench.proc.stage is Stage.FAILED and out.code is DockError.STAGING_FAILED
    assert out.message == f'robot2 did not reach its staging pose: {stale}'
    # a retried staging that then arrives goes on to arming
    late = Bench(arm=False)
    late.proc.checked()
    assert late.proc.staging_ended(False, 0.4, False, stale, pose_stale=True) is None
    assert late.proc.staging_ended(True, 0.0, False) is None and late.proc.stage is Stage.ARMING
    # other failures are not retried
    blocked = Bench(arm=False)
    blocked.proc.checked()
    assert blocked.proc.staging_ended(False, 0.4, False, 'preempted').code is DockError.STAGING_FAILED


def test_an_interlock_that_overruns_backs_off_and_retries_until_the_limit():
    b = Bench(SequenceConfig(max_retries=1, interlock_margin_s=1.0))
    b.run_until(Stage.BACKING_OFF)                         # no latch: the overrun is a miss
    assert b.proc.status.retry == 1 and 'no latch after' in b.proc.transitions[-1][2]
    assert b.proc.feedback_state is DockState.STAGING
    b.run_until(Stage.ALIGNING)                            # back at the standoff, aligned again
    b.run_until(Stage.FAILED)                              # the second miss: retries exhausted
    assert b.proc.outcome.code is DockError.LATCH_FAILED
    assert 'retry limit 1' in b.proc.outcome.message
    assert stages(b.proc)[3:] == [Stage.ALIGNING, Stage.INTERLOCKING, Stage.BACKING_OFF,
                                  Stage.ALIGNING, Stage.INTERLOCKING, Stage.FAILED]
    cmd, _ = b.step()
    assert (cmd.vx, cmd.vy, cmd.wz) == (0.0, 0.0, 0.0)      # ended: no more motion


def test_a_silent_sensor_fails_the_alignment_and_a_stale_pose_fails_the_robot():
    b = Bench(SequenceConfig(sensor_timeout_s=0.5))
    b.step()
    b.run_until(Stage.FAILED, sensor=False)
    assert b.proc.outcome.code is DockError.ALIGNMENT_FAILED and 'no reading' in b.proc.outcome.message
    c = Bench()
    c.step()
    out = c.proc.lost('no pose of robot2 for 0.60 s')
    assert c.proc.stage is Stage.FAILED and out.code is DockError.ROBOT_UNRESPONSIVE


@pytest.mark.parametrize('stage', [Stage.CHECKING, Stage.STAGING, Stage.ARMING, Stage.ALIGNING,
                                   Stage.INTERLOCKING])
def test_cancel_ends_any_stage_before_the_latch(stage):
    b = Bench(arm=False)
    p = b.proc
    for event in (p.checked, lambda: p.staging_ended(True, 0.0, False), lambda: p.armed(True)):
        if p.stage is stage:
            break
        event()
    if stage is Stage.INTERLOCKING:
        b.run_until(Stage.INTERLOCKING)
    assert p.stage is stage
    out = p.cancel()
    assert p.stage is Stage.CANCELED and out.code is DockError.CANCELED
    assert p.latch_armed == (stage in (Stage.ALIGNING, Stage.INTERLOCKING))
