"""The two RobotDriver implementations (omnifleet_core/driver.py) against the same expectations: a
commanded motion comes back as odometry that agrees with the truth, the gyro reports the turn, the
latch switch is the world's (or the MCU's) switch, a command not renewed stops the wheels. The serial
driver runs over a pty against the simulated STM32 running the firmware's C."""
from __future__ import annotations

import math
import threading
import time

import pytest

from omnifleet_core.driver import DriverUpdate, LinkState, RobotDriver
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.protocol.host_link import HostLink, HostLinkConfig
from omnifleet_core.sim.driver import MAX_STALL_S, MAX_STEP_S, RealTimeStepper, SimDriver
from omnifleet_core.sim.world import SimWorld

TWIST = (0.1, 0.0, 0.5)          # vx [m/s], vy [m/s], wz [rad/s]


def _moved(a: Pose2D, b: Pose2D) -> float:
    return math.hypot(b.x - a.x, b.y - a.y)


def test_sim_driver_odometry_gyro_and_latch_follow_the_world():
    world = SimWorld([Pose2D(1.0, 1.0, 0.0)], 'ideal', seed=1)
    driver = SimDriver(world, 0, Pose2D(1.0, 1.0, 0.0), command_timeout_s=0.5)
    assert isinstance(driver, RobotDriver) and driver.link_state is LinkState.OK
    got: list[DriverUpdate] = []
    driver.start(got.append)
    driver.sample(0.0)                    # the baseline: the first sample takes the counts
    driver.set_wheel_speeds(inverse_kinematics(*TWIST))
    for _ in range(50):                   # 1 s of plant time
        world.step(0.02)
        driver.sample(0.02)
    last = got[-1]
    truth = world.true_pose(0)
    assert len(got) == 51
    assert _moved(Pose2D(1.0, 1.0, 0.0), truth) > 0.08
    assert last.pose.distance_to(truth) < 1e-3 and abs(last.pose.theta - truth.theta) < 1e-3
    assert last.twist == pytest.approx(TWIST, abs=1e-3)
    assert list(last.wheel_speeds_rad_s) == pytest.approx(list(inverse_kinematics(*TWIST)), abs=1e-3)
    assert last.gyro_period_s > 0 and last.gyro_z_rad_s == pytest.approx(TWIST[2], abs=1e-3)
    assert last.host_time_s == pytest.approx(world.clock_offset_s + world.time_s)
    assert last.distance_m == pytest.approx(driver.odometry.distance_m)
    assert last.latch_engaged is False
    assert driver.set_latch(True) and world.latches[0].armed
    assert driver.set_latch(False) and not world.latches[0].armed
    # A re-seed: the next update reports the seed, carried on by the motion since the last sample.
    seed = Pose2D(last.pose.x + 0.05, last.pose.y - 0.03, last.pose.theta + 0.1)
    assert driver.reseed_odometry(seed) == last.pose
    world.step(0.02)
    after = driver.sample(0.02)
    assert after.pose.distance_to(seed.compose(world.true_pose(0).relative_to(truth))) < 1e-6
    # The command holds for command_timeout_s of real time, then the wheels stop.
    driver.expire(driver.last_command_s + 0.4)
    assert any(abs(w) > 0 for w in world.plant.commanded[0])
    driver.expire(driver.last_command_s + 0.6)
    assert not any(world.plant.commanded[0])


def test_sim_driver_saturates_by_one_factor():
    world = SimWorld([Pose2D()], 'ideal')
    driver = SimDriver(world, 0)
    limit = world.params.max_wheel_speed_rad_s
    driver.set_wheel_speeds((4 * limit, -2 * limit, 0.0))
    assert list(world.plant.commanded[0]) == pytest.approx([limit, -limit / 2, 0.0])


def test_real_time_stepper_chunks_expires_and_pauses_across_a_stall():
    world = SimWorld([Pose2D(), Pose2D(0.0, 1.0, 0.0)], 'ideal')
    a, b = SimDriver(world, 0, command_timeout_s=0.15), SimDriver(world, 1, command_timeout_s=10.0)
    stepper = RealTimeStepper(world, [a, b])
    wheels = inverse_kinematics(0.1, 0.0, 0.0)
    a.set_wheel_speeds(wheels)
    b.set_wheel_speeds(wheels)
    t0 = a.last_command_s
    stepper._last = t0
    # 0.35 s in chunks of at most MAX_STEP_S (4 of 0.0875 s): robot a's command is stale at the end
    # of the second chunk, so a moves for one chunk only; b for all four.
    assert stepper.advance(t0 + 0.35) == pytest.approx(0.35)
    assert world.time_s == pytest.approx(0.35)
    assert math.ceil(0.35 / MAX_STEP_S) == 4
    assert world.true_pose(0).x == pytest.approx(0.1 * 0.0875, abs=1e-6)
    assert world.true_pose(1).x == pytest.approx(0.1 * 0.35, abs=1e-6)
    # A stall beyond MAX_STALL_S pauses the world: plant time moves MAX_STALL_S, the clock offset
    # takes the rest, so plant time + offset is still the real time.
    before = world.clock_offset_s + world.time_s
    assert stepper.advance(t0 + 0.35 + 60.0) == pytest.approx(MAX_STALL_S)
    assert world.clock_offset_s + world.time_s == pytest.approx(before + 60.0)
    # Stepped elsewhere (a BoardLoop): only the commands expire.
    outside = RealTimeStepper(world, [b], stepped_elsewhere=True)
    t = world.time_s
    outside.advance(b.last_command_s + 11.0)
    assert world.time_s == t and not any(world.plant.commanded[1])


def test_host_link_targets_hold_then_zero():
    link = HostLink(HostLinkConfig(targets_hold_s=0.3))
    link.set_wheel_speeds((1.0, 2.0, 3.0), now_s=10.0)
    link.poll(10.2)
    assert link._targets != (0, 0, 0)
    link.poll(10.31)
    assert link._targets == (0, 0, 0)
    held = HostLink()
    held.set_wheel_speeds((1.0, 2.0, 3.0), now_s=10.0)
    held.poll(1000.0)
    assert held._targets != (0, 0, 0)


def _wait(cond, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


@pytest.mark.timeout(60)
def test_serial_driver_over_a_pty_against_the_firmware(tmp_path):
    from omnifleet_core.protocol.serial_driver import SerialDriver
    from omnifleet_core.sim.mcu import SimulatedMcu
    switch = threading.Event()
    mcu = SimulatedMcu(seed=3, link_path=str(tmp_path / 'tty'), latch_sensor=switch.is_set).start()
    driver = SerialDriver(mcu.port, HostLinkConfig(targets_hold_s=0.3), Pose2D(1.0, 2.0, 0.5))
    assert isinstance(driver, RobotDriver)
    got: list[DriverUpdate] = []
    assert not driver.set_latch(True)              # not configured yet: refused
    driver.start(got.append)
    try:
        assert _wait(lambda: driver.link_state is LinkState.OK and got, 20), driver.link_state
        assert driver.set_latch(True) and _wait(lambda: mcu.latch_actuator_on, 5)
        assert got[-1].latch_engaged is False
        switch.set()
        assert _wait(lambda: got[-1].latch_engaged is True, 5)
        start_true = mcu.plant.true_pose()
        wheels = inverse_kinematics(*TWIST)
        # The navigate server's 20 Hz, for 1.5 s and until the robot truly moved 0.1 m (within
        # 10 s): a starved host renews late, and the MCU's 0.1 s command watchdog brakes meanwhile
        # (at load 43 it moved 53 mm in 1.5 s).
        start = time.monotonic()
        while time.monotonic() - start < 10 and (
                time.monotonic() - start < 1.5 or _moved(start_true, mcu.plant.true_pose()) < 0.1):
            driver.set_wheel_speeds(wheels)
            time.sleep(0.05)
        # Not renewed: zero after targets_hold_s (0.3 s), then the PID brings the wheels to rest.
        assert _wait(lambda: mcu.applied[-1].targets_counts_s == (0, 0, 0), 2)
        assert _wait(lambda: max(abs(w) for w in mcu.plant.wheel_speeds) < 0.05, 5)
        time.sleep(0.1)
        last, truth = got[-1], mcu.plant.true_pose()
        moved_true = _moved(start_true, truth)
        assert moved_true > 0.08
        assert _moved(Pose2D(1.0, 2.0, 0.5), last.pose) == pytest.approx(moved_true, abs=0.005)
        assert (last.pose.theta - 0.5) == pytest.approx(truth.theta - start_true.theta, abs=0.01)
        # A re-seed (on the link thread's lock): the next STATE frames report it, the robot at rest.
        seed = Pose2D(last.pose.x - 0.04, last.pose.y + 0.02, last.pose.theta - 0.05)
        driver.reseed_odometry(seed)
        seen = len(got)
        assert _wait(lambda: len(got) > seen + 2, 5)
        assert got[-1].pose.distance_to(seed) < 0.002 and abs(got[-1].pose.theta - seed.theta) < 0.002
        assert any(abs(u.gyro_z_rad_s - TWIST[2]) < 0.03 for u in got)
        assert all(u.gyro_period_s >= 0 for u in got) and sum(u.gyro_period_s for u in got) > 1.5
        assert 0 <= time.monotonic() - last.host_time_s < 1.0
        values = driver.diagnostic_values()
        assert values['state'] == 'ok' and values['firmware_version'] == '1.0'
        assert int(values['frames_ok']) > 100
    finally:
        driver.stop()
        mcu.stop()
