"""TruthSteps (omnifleet_core/sim/truth_steps.py): a jump in the ground truth is told from samples
the judge missed by the simulator's stamps, and a restarted simulator that lost the world is
caught."""
import math

import pytest

from omnifleet_core.sim.truth_steps import TOP_SPEED_M_S, TruthSteps

PERIOD_S = 0.02      # the simulator's 50 Hz


def _drive(steps: TruthSteps, writer, t0: float, x0: float, duration_s: float,
           speed_m_s: float = 0.2, missed=None) -> tuple[float, float]:
    """robot1 driving along x from ``x0`` at ``t0``, one sample a tick, except the ticks whose time
    falls in ``missed`` (start, end) [s]; returns (time, x) after the last tick."""
    t, x = t0, x0
    for _ in range(round(duration_s / PERIOD_S)):
        t += PERIOD_S
        x += speed_m_s * PERIOD_S
        if missed is None or not missed[0] <= t < missed[1]:
            steps.add('robot1', writer, t, x, 1.0)
    return t, x


def test_the_top_speed_is_the_kiwi_drive_at_full_duty_in_its_fastest_direction():
    # 110 rpm x 29 mm = 0.334 m/s at the rim; perpendicular to one wheel's axis: / cos 30.
    assert TOP_SPEED_M_S == pytest.approx(110 * 2 * math.pi / 60 * 0.029 / math.cos(math.pi / 6))
    assert TOP_SPEED_M_S == pytest.approx(0.386, abs=0.001)


def test_samples_the_judge_missed_are_no_jump():
    # 1.5 s of samples lost mid-move (a starved test process): 0.30 m between two consecutive
    # messages, which a fixed 8 cm bound took for a jump.
    steps = TruthSteps()
    _drive(steps, 'sim', 0.0, 0.0, 4.0, missed=(1.0, 2.5))
    assert steps.max_step_m == pytest.approx(0.30, abs=0.005)
    assert steps.jumps == []


def test_a_jump_within_one_simulator_is_caught_at_any_rate():
    steps = TruthSteps()
    t, x = _drive(steps, 'sim', 0.0, 0.0, 1.0)
    t, x = t + PERIOD_S, x + 0.10
    steps.add('robot1', 'sim', t, x, 1.0)                         # 10 cm in one tick
    assert len(steps.jumps) == 1 and 'robot1 jumped 0.100 m' in steps.jumps[0], steps.jumps
    steps.reset()
    # A gap does not hide a jump: 1 s apart on the stamps, 1 m apart (the robot can do 0.39 m).
    t, x = t + 1.0, x + 1.0
    steps.add('robot1', 'sim', t, x, 1.0)
    assert len(steps.jumps) == 1 and '1.000 s apart on the stamps' in steps.jumps[0], steps.jumps
    # Driving on at the top speed is no jump.
    steps.reset()
    _drive(steps, 'sim', t, x, 1.0, speed_m_s=TOP_SPEED_M_S)
    assert steps.jumps == []


def test_a_restarted_simulator_must_resume_the_world_where_it_was():
    steps = TruthSteps()
    t, x = _drive(steps, 'old', 0.0, 0.25, 2.0)                  # from the launch pose, 0.4 m on
    # The old simulator dies; 5 s later a new one resumes within 2 cm (its state file): no jump,
    # and it drives on.
    _drive(steps, 'new', t + 5.0, x - 0.02, 1.0)
    assert steps.jumps == []
    # A new simulator that starts over at the launch pose (0.4 m back after a 5 s restart, which a
    # robot at 0.39 m/s could drive): a jump.
    t, x = _drive(steps, 'new', 10.0, 0.25 + 0.4, 0.2)
    steps.add('robot1', 'newer', t + 5.0, 0.25, 1.0)
    assert len(steps.jumps) == 1 and 'a restarted simulator' in steps.jumps[0], steps.jumps
    assert steps.where == ('robot1', (pytest.approx(x), 1.0), (0.25, 1.0))


def test_each_robot_is_judged_on_its_own_samples_and_bad_limits_are_refused():
    steps = TruthSteps()
    steps.add('robot1', 'sim', 0.0, 0.0, 0.0)
    steps.add('robot2', 'sim', 0.01, 3.0, 0.0)                    # another robot, elsewhere
    steps.add('robot1', 'sim', 0.02, 0.004, 0.0)
    assert steps.jumps == [] and steps.max_step_m == pytest.approx(0.004)
    for bad in (dict(speed_m_s=-1.0), dict(margin_m=math.nan), dict(resume_m=math.inf)):
        with pytest.raises(ValueError):
            TruthSteps(**bad)


def test_the_last_samples_of_a_killed_simulator_the_judge_missed_widen_its_allowance():
    # The judge heard the old simulator until 1.0 s; it was killed at 1.5 s: the robot may have
    # driven 0.5 s on, unseen (0.19 m at the top speed), before the world was saved.
    steps = TruthSteps()
    _drive(steps, 'old', 0.0, 0.0, 1.0)
    steps.killed_at(1.5)
    steps.add('robot1', 'new', 4.0, 0.2 + 0.10, 1.0)     # resumed 10 cm on from the last heard
    assert steps.jumps == []
    steps.add('robot1', 'newer', 8.0, 0.3 + 0.08 + 0.01, 1.0)  # the kill long before: 8 cm only
    assert len(steps.jumps) == 1 and 'allowed 0.080 m' in steps.jumps[0], steps.jumps
