"""Fault tests of the serial link over a real pseudo-terminal: the host link (as the bridge's serial driver runs it)
against the simulated STM32, with corrupted and dropped frames, garbage, an outage, the port vanishing
and an MCU reboot. Each scenario runs a few seconds of real time."""
from __future__ import annotations

import dataclasses
import math
import time

import pytest

from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.protocol import CommandFrame, StateFrame, StatusFlags, StreamDecoder, decode_block
from omnifleet_core.protocol.host_link import HostLink, HostLinkConfig, LinkState
from omnifleet_core.protocol.serial_link import LinkDriver, SerialTransport
from omnifleet_core.sim.mcu import TICK_US, LinkFaults, SimulatedMcu, frame_fate

TWIST = (0.15, 0.05, 0.4)       # vx [m/s], vy [m/s], wz [rad/s]


class Run:
    """One simulated MCU and one host link driver, with a record of what the host saw."""

    def __init__(self, tmp_path, faults: LinkFaults, seed: int):
        self.mcu = SimulatedMcu(faults=faults, seed=seed, link_path=str(tmp_path / 'mcu.tty'))
        self.updates: list[tuple[int, Pose2D]] = []     # (MCU time [us], pose)
        self.transitions: list[tuple[float, LinkState, LinkState]] = []
        self.driver = LinkDriver(SerialTransport(self.mcu.port, reopen_period_s=0.2), HostLink(),
                                 on_update=lambda u: self.updates.append((u.state.mcu_time_us, u.pose)),
                                 on_state=lambda a, b: self.transitions.append((time.monotonic(), a, b)))

    def __enter__(self):
        self.mcu.start()
        self.driver.start()
        self.t0 = time.monotonic()
        return self

    def __exit__(self, *exc):
        self.driver.stop()
        self.mcu.stop()

    def drive(self, seconds: float, actions: dict[float, callable] | None = None) -> None:
        """Command TWIST at 20 Hz (like the navigate server) for ``seconds``; run actions at times."""
        pending = sorted((actions or {}).items())
        wheels = inverse_kinematics(*TWIST)
        end = time.monotonic() + seconds
        start = time.monotonic()
        while time.monotonic() < end:
            while pending and time.monotonic() - start >= pending[0][0]:
                pending.pop(0)[1]()
            self.driver.set_wheel_speeds(wheels)
            time.sleep(0.05)

    def drive_until(self, done: callable, timeout_s: float) -> None:
        """Command TWIST at 20 Hz until ``done()`` or ``timeout_s`` (a loaded machine is slow)."""
        end = time.monotonic() + timeout_s
        while not done() and time.monotonic() < end:
            self.drive(0.05)

    def settle(self) -> None:
        """Command zero and wait until the wheels (the PID against the motors' lag) are at rest, but
        for the PID's hunt of about a count per step, and the host has the frame that says so, and
        until the link is OK (bounded: a loaded machine runs the MCU clock slow, and can hold a
        STATE frame back past the host's stale_after_s, 0.1 s, for a moment: at load 40 the link
        was STALE at the instant of the check in 2 of 8 tests)."""
        self.driver.set_wheel_speeds((0.0, 0.0, 0.0))
        time.sleep(0.3)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and max(abs(w) for w in self.mcu.plant.wheel_speeds) > 0.05:
            self.driver.set_wheel_speeds((0.0, 0.0, 0.0))
            time.sleep(0.05)
        time.sleep(0.1)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and self.driver.link.state is not LinkState.OK:
            self.driver.set_wheel_speeds((0.0, 0.0, 0.0))
            time.sleep(0.05)

    def odometry_error_m(self) -> float:
        return self.driver.link.pose.distance_to(self.mcu.plant.true_pose())

    def heading_error_rad(self) -> float:
        d = self.driver.link.pose.theta - self.mcu.plant.true_pose().theta
        return abs((d + math.pi) % (2 * math.pi) - math.pi)

    def assert_no_jump(self, speed_m_s: float = 0.2, slack_m: float = 0.002) -> None:
        """Each odometry step is at most what the robot can travel in the MCU time between the two
        STATE frames (however many frames were lost in between); across an MCU reboot (its clock went
        back) the pose must not move at all beyond the slack."""
        for (t0, a), (t1, b) in zip(self.updates, self.updates[1:]):
            dt = ((t1 - t0 + 2**31) % 2**32 - 2**31) * 1e-6
            allowed = slack_m + (speed_m_s * dt if dt > 0 else 0.0)
            assert a.distance_to(b) <= allowed, f'odometry jumped {a.distance_to(b):.4f} m in {dt:.3f} s'

    def assert_no_forged_command(self) -> None:
        forged = [c for c in self.mcu.applied if dataclasses.astuple(c) not in self.mcu.genuine]
        assert self.mcu.applied and not forged, f'{len(forged)} corrupted commands were applied'

    def time_of(self, state: LinkState, after: float = 0.0) -> float | None:
        for t, _, b in self.transitions:
            if b is state and t >= after:
                return t
        return None


def test_corruption_drops_garbage_each_way(tmp_path):
    faults, seed = LinkFaults(corrupt=0.01, drop=0.01, garbage=2.0), 7
    # Each frame's fate comes from the seed and its index, not from timing: with this seed the MCU
    # drops its 28th frame to the host and the host's 33rd frame to it, both well inside the run
    # (about 400 frames out and 80 in).
    first_drop = {d: next(k for k in range(1000) if frame_fate(seed, d, k, faults).drop) for d in ('in', 'out')}
    assert first_drop['out'] < 60 and first_drop['in'] < 40, first_drop
    with Run(tmp_path, faults, seed=seed) as run:
        run.drive(4.0)
        # Past both first drops and two garbage bursts: in 4 s on an idle machine; a loaded one
        # handshakes and sends late, so wait for it (the fates come from the seed, not the time).
        mcu = run.mcu.stats
        run.drive_until(lambda: (mcu.frames_in_raw > first_drop['in'] + 5
                                 and mcu.frames_out > first_drop['out'] + 5 and mcu.garbage_bursts >= 2),
                        20.0)
        run.settle()
        stats, mcu = run.driver.link.stats, run.mcu.stats
    run.assert_no_forged_command()
    assert mcu.frames_in_raw > first_drop['in'] and mcu.frames_out > first_drop['out'], mcu
    assert mcu.garbage_bursts >= 2 and stats.frames_bad >= 2, (mcu, stats)
    assert mcu.frames_out_dropped >= 1 and mcu.frames_in_dropped >= 1, mcu
    assert stats.state_frames_missed >= 1
    # Odometry from cumulative counts: lost frames lose nothing.
    assert run.odometry_error_m() < 0.003 and run.heading_error_rad() < 0.01
    run.assert_no_jump()
    assert run.driver.link.state is LinkState.OK and stats.mcu_reboots == 0


def test_heavy_corruption_never_applies_a_bad_frame(tmp_path):
    with Run(tmp_path, LinkFaults(corrupt=0.2, garbage=5.0), seed=5) as run:
        run.drive(3.0)
        # About 60 frames to the MCU in 3 s; at 20 % a loaded machine's handshake may take longer.
        run.drive_until(lambda: run.mcu.stats.frames_in_raw >= 60, 20.0)
        run.settle()
        stats, mcu = run.driver.link.stats, run.mcu.stats
    assert mcu.frames_in_corrupted >= 20 and stats.frames_bad >= 30
    run.assert_no_forged_command()
    assert run.odometry_error_m() < 0.003


OUTAGE_S = 0.5     # the link carries nothing for this long [s]


def test_outage_brakes_within_100ms_and_recovers(tmp_path):
    with Run(tmp_path, LinkFaults(), seed=2) as run:
        marks = {}

        def outage():
            marks['start'] = time.monotonic()
            run.mcu.outage(OUTAGE_S)
        run.drive(3.0, {1.5: outage})
        run.drive_until(lambda: run.time_of(LinkState.OK, marks['start'] + OUTAGE_S) is not None, 10.0)
        run.settle()
        link = run.driver.link
    start = marks['start']
    timeouts = [e for e in run.mcu.events_of('watchdog_timeout') if e.time_s >= start]
    assert timeouts, 'the MCU watchdog did not fire during the outage'
    # The link went quiet at `start`; the last command came up to 20 ms before, so the 100 ms watchdog
    # stops the motors 80-101 ms after `start`. The simulated MCU runs in its own clock: the watchdog
    # is polled at each 1 kHz SysTick, so it fires at the first tick at or after 100 ms, less than one
    # tick late (the C watchdog's timing itself is checked in firmware/test).
    fire = timeouts[0].detail
    assert 0.1 <= fire.since_command_s < 0.1 + TICK_US * 1e-6, fire
    # The host calls the link stale during the outage and OK after it (wall clock, threads of this
    # process: the bounds leave room for a loaded machine's scheduling pauses).
    stale_at = run.time_of(LinkState.STALE, start)
    assert stale_at is not None and stale_at - start <= OUTAGE_S, stale_at and stale_at - start
    # OK again once the outage is over (not before: the link is still stale at its end). A frame the
    # MCU sent before the outage may reach a loaded host after `start`, so an OK between is allowed.
    back_at = run.time_of(LinkState.OK, start + OUTAGE_S)
    assert back_at is not None and back_at - start <= OUTAGE_S + 1.0, run.transitions
    # (>= 1: on a heavily loaded machine a scheduling pause of 100 ms elsewhere in the run also counts)
    assert link.stats.stale_events >= 1 and link.state is LinkState.OK
    # The MCU cleared its fault on the first newer command and drove again.
    assert any(c.targets_counts_s != (0, 0, 0) and t > start + OUTAGE_S
               for c, t in zip(run.mcu.applied, run.mcu.applied_s))
    assert run.odometry_error_m() < 0.003
    run.assert_no_jump()


def test_port_vanishes_for_2s_and_comes_back(tmp_path):
    with Run(tmp_path, LinkFaults(), seed=3) as run:
        marks = {}

        def vanish():
            marks['start'] = time.monotonic()
            run.mcu.vanish(2.0)
        run.drive(4.0, {1.0: vanish})
        # Back about 0.2 s (the reopen period) and a handshake after the port returns; wait for it
        # rather than for a fixed time, since a loaded machine reopens and answers late.
        run.drive_until(lambda: run.time_of(LinkState.OK, marks['start'] + 1.0) is not None, 6.0)
        run.settle()
        link = run.driver.link
    start = marks['start']
    lost = run.time_of(LinkState.DISCONNECTED, start)
    back = run.time_of(LinkState.OK, start + 1.0)
    assert lost is not None and lost - start < 0.5, run.transitions
    # OK again after the port came back (a reopen period, 0.2 s, and a handshake later; a loaded
    # machine's threads reopen and answer late).
    reappeared = run.mcu.events_of('reappear')[0].time_s
    assert back is not None and reappeared <= back <= reappeared + 2.0, (back and back - start, run.transitions)
    assert link.stats.port_losses == 1 and link.stats.port_opens == 2
    assert run.mcu.events_of('watchdog_timeout'), 'the MCU must brake while the port is gone'
    assert link.state is LinkState.OK
    assert run.odometry_error_m() < 0.003
    run.assert_no_jump()


def test_mcu_reboot_rebaselines_without_a_jump(tmp_path):
    with Run(tmp_path, LinkFaults(), seed=4) as run:
        run.drive(3.0, {1.5: run.mcu.reboot})
        # The host handshakes again and drives on; a loaded machine does it late.
        run.drive_until(lambda: run.driver.link.stats.hellos_acked >= 2, 10.0)
        run.drive(0.5)
        run.settle()
        link = run.driver.link
    assert link.stats.mcu_reboots == 1 and link.stats.hellos_acked == 2
    assert link.state is LinkState.OK
    # Counts restarted at zero on the MCU; the host's pose continued. What moved between the last
    # frame before the reboot and the first after it (at most a few ms of motion) is lost.
    run.assert_no_jump()
    assert run.odometry_error_m() < 0.005
    reboot_s = run.mcu.events_of('boot')[-1].time_s
    assert any(c.targets_counts_s != (0, 0, 0) and t > reboot_s
               for c, t in zip(run.mcu.applied, run.mcu.applied_s)), 'no driving after the reboot'


def test_everything_at_once(tmp_path):
    """The issue's list in one run: 1 % corruption and drops and garbage throughout, an outage (on
    the fault schedule), then a reboot, then the port vanishing for 2 s. Each fault comes once the
    host has seen the one before (events, not times: with the reboot and the vanish scheduled 1 s
    apart, a starved host at load 43 saw no frame between them and no reboot)."""
    faults = LinkFaults.parse('corrupt=0.01,drop=0.01,garbage=1,outage_at=1.0,outage_s=0.2')
    with Run(tmp_path, faults, seed=9) as run:
        link = run.driver.link
        run.drive_until(lambda: link.stats.stale_events >= 1 and link.state is LinkState.OK
                        and run.mcu.events_of('outage'), 10.0)
        run.drive(0.5)
        run.mcu.reboot()
        run.drive_until(lambda: link.stats.mcu_reboots >= 1 and link.state is LinkState.OK, 10.0)
        run.drive(0.5)
        run.mcu.vanish(2.0)
        run.drive_until(lambda: link.stats.port_opens >= 2 and link.state is LinkState.OK, 10.0)
        run.drive(0.5)
        run.settle()
        link = run.driver.link
    run.assert_no_forged_command()
    assert link.stats.mcu_reboots == 1 and link.stats.port_losses == 1 and link.stats.stale_events >= 1
    assert link.state is LinkState.OK
    run.assert_no_jump()
    assert run.odometry_error_m() < 0.01


# Pure HostLink checks (no pty) ------------------------------------------------------------------

def _state(seq, t_us, counts, status=int(StatusFlags.CONFIGURED)):
    from omnifleet_core.protocol import encode_frame
    return encode_frame(StateFrame(seq, t_us, counts, status=status))


def _ack_hello(link: HostLink, now: float) -> None:
    from omnifleet_core.protocol import HelloAckFrame, encode_frame
    hello = link.on_open(now)
    frame = decode_block(hello[:-1])
    link.on_bytes(encode_frame(HelloAckFrame(0, frame.seq, 0x100, 1)), now)
    assert link.state is LinkState.OK


def _commands(data: bytes) -> list[CommandFrame]:
    return [f for f in StreamDecoder().feed(data) if isinstance(f, CommandFrame)]


def test_stale_link_commands_zero_with_brake_and_holds_odometry():
    link = HostLink()
    _ack_hello(link, 0.0)
    link.set_wheel_speeds((5.0, -2.5, -2.5), 0.0)
    link.on_bytes(_state(0, 0, (0, 0, 0)), 0.0)
    link.on_bytes(_state(1, 10_000, (30, -15, -15)), 0.01)
    pose = link.pose
    out = link.poll(0.03)
    assert _commands(out)[0].targets_counts_s == tuple(round(w * 3960 / (2 * math.pi)) for w in (5.0, -2.5, -2.5))
    out = link.poll(0.12)   # 110 ms after the last state frame
    assert link.state is LinkState.STALE
    cmd = _commands(out)[0]
    assert cmd.targets_counts_s == (0, 0, 0) and cmd.brake
    assert link.pose == pose
    link.on_bytes(_state(2, 120_000, (60, -30, -30)), 0.13)
    assert link.state is LinkState.OK and link.pose != pose


def test_a_hello_ack_between_states_is_no_missing_frame():
    # The MCU numbers all its frames with one counter: a HELLO_ACK (a retried HELLO answered twice,
    # on a busy host) takes a seq between two STATE frames. Only a real gap counts.
    from omnifleet_core.protocol import HelloAckFrame, encode_frame
    link = HostLink()
    _ack_hello(link, 0.0)
    link.on_bytes(_state(1, 0, (0, 0, 0)), 0.0)
    link.on_bytes(encode_frame(HelloAckFrame(2, 0, 0x100, 1)), 0.005)
    link.on_bytes(_state(3, 10_000, (0, 0, 0)), 0.01)
    assert link.stats.state_frames_missed == 0
    link.on_bytes(_state(5, 30_000, (0, 0, 0)), 0.03)          # seq 4 lost
    assert link.stats.state_frames_missed == 1


def test_hello_retry_fast_then_slow():
    link = HostLink(HostLinkConfig(hello_retry_s=0.1, hello_fast_tries=3, hello_slow_retry_s=1.0))
    link.on_open(0.0)
    sent = [t / 100 for t in range(0, 500) if link.poll(t / 100)]
    assert sent[:2] == pytest.approx([0.1, 0.2])
    assert sent[2:5] == pytest.approx([1.2, 2.2, 3.2])
    assert link.stats.hellos_sent == 7 and link.state is LinkState.HANDSHAKE
    assert not _commands(link.set_wheel_speeds((1, 1, 1), 4.0)), 'no command before the ack'


def test_an_ack_of_an_earlier_hello_of_the_handshake_counts():
    # A slow host: the MCU's answer to the first HELLO arrives after the retry went out. Taking only
    # the newest HELLO's answer, a round trip longer than the retry period never completed.
    from omnifleet_core.protocol import HelloAckFrame, encode_frame
    link = HostLink(HostLinkConfig(hello_retry_s=0.1))
    first = decode_block(link.on_open(0.0)[:-1])
    assert link.poll(0.1)                                         # the retry
    link.on_bytes(encode_frame(HelloAckFrame(0, first.seq, 0x100, 1)), 0.15)
    assert link.state is LinkState.OK and link.stats.hellos_acked == 1
    # An answer to a HELLO of an earlier handshake (before a reopen) does not.
    old = decode_block(link.on_open(1.0)[:-1])
    link.on_open(2.0)
    link.on_bytes(encode_frame(HelloAckFrame(1, old.seq, 0x100, 1)), 2.05)
    assert link.state is LinkState.HANDSHAKE


def test_clock_going_back_is_a_reboot_and_large_count_gaps_integrate():
    link = HostLink()
    _ack_hello(link, 0.0)
    link.on_bytes(_state(0, 5_000_000, (2**31 - 10, 0, 0)), 0.0)
    # 1 m along wheel 1's rim in one frame, across the int32 wrap (an outage while the wheel turned).
    counts = round(1.0 / 0.029 * 3960 / (2 * math.pi))
    wrapped = (2**31 - 10 + counts + 2**31) % 2**32 - 2**31
    link.on_bytes(_state(1, 6_000_000, (wrapped, 0, 0)), 1.0)
    dx, dy, dth = 2 / 3 * 1.0, 0.0, 1.0 / (3 * 0.10)
    assert link.pose.theta == pytest.approx(dth - 2 * math.pi if dth > math.pi else dth, abs=1e-3)
    before = link.pose
    link.on_bytes(_state(0, 20_000, (5, 5, 5)), 1.01)       # clock went back: reboot
    assert link.stats.mcu_reboots == 1 and link.state is LinkState.HANDSHAKE
    assert link.pose == before
    link.on_bytes(_state(1, 30_000, (5 + 396, 5 + 396, 5 + 396)), 1.02)   # pure rotation, 0.1 rev
    assert (link.pose.theta - before.theta) % (2 * math.pi) == pytest.approx(0.1 * 2 * math.pi * 0.029 / 0.10, abs=1e-3)


def test_latch_command_is_repeated_until_changed():
    from omnifleet_core.protocol import LatchCommand
    link = HostLink()
    assert link.set_latch(LatchCommand.ENGAGE, 0.0) == b''      # not configured: nothing sent
    _ack_hello(link, 0.0)
    link.on_bytes(_state(0, 0, (0, 0, 0)), 0.0)
    assert _commands(link.set_latch(LatchCommand.ENGAGE, 0.0))[0].latch is LatchCommand.ENGAGE
    # Every later command repeats it (a lost frame cannot lose the engage), wheel targets or not.
    assert _commands(link.poll(0.02))[0].latch is LatchCommand.ENGAGE
    assert _commands(link.set_wheel_speeds((1, 1, 1), 0.03))[0].latch is LatchCommand.ENGAGE
    assert _commands(link.set_latch(LatchCommand.RELEASE, 0.04))[0].latch is LatchCommand.RELEASE
    assert _commands(link.poll(0.07))[0].latch is LatchCommand.RELEASE


def test_mcu_clock_maps_readings_to_host_time():
    from omnifleet_core.protocol.host_link import McuClock
    import random
    rng = random.Random(1)
    clock = McuClock()
    offset = 1000.0                 # host time when the MCU booted
    drift = 50e-6                   # the MCU crystal runs 50 ppm slow
    worst = 0.0
    for k in range(3000):           # 30 s of STATE frames, across the u32 microsecond wrap
        mcu_us = (2**32 - 1_000_000 + k * 10_000) % 2**32
        true_host = offset + (k * 0.010) * (1 + drift)
        arrival = true_host + 0.0005 + rng.expovariate(1 / 0.004)   # transport delay, jitter
        mapped = clock.update(mcu_us, arrival)
        if k > 100:
            worst = max(worst, abs(mapped - true_host))
    assert worst < 0.0015, worst    # within 1.5 ms of when the readings were taken


def test_counts_faster_than_the_wheels_can_turn_are_not_motion():
    # A CRC-valid STATE frame whose counts jumped by half the int32 range in 10 ms (a corrupted
    # frame that passed the CRC, an encoder counter glitch): without a bound it would be 134,000
    # odometry pieces and a pose kilometres away. It is counted and re-baselined; the pose holds.
    link = HostLink()
    _ack_hello(link, 0.0)
    link.on_bytes(_state(0, 0, (0, 0, 0)), 0.0)
    link.on_bytes(_state(1, 10_000, (30, -15, -15)), 0.01)
    pose = link.pose
    t0 = time.perf_counter()
    link.on_bytes(_state(2, 20_000, (2**31 - 1, -2**31, 5)), 0.02)
    assert time.perf_counter() - t0 < 1.0            # it took 20 s on a loaded machine
    assert link.pose == pose and link.stats.implausible_states == 1
    # Motion resumes from the new baseline.
    link.on_bytes(_state(3, 30_000, (2**31 - 1 + 0, -2**31 + 30, 5 - 15)), 0.03)
    assert link.stats.implausible_states == 1 and link.pose != pose
    assert link.pose.distance_to(pose) < 0.01
    # The bound follows the MCU time a frame covers: 1 s allows what the wheels turn in 1 s.
    assert link.max_count_delta(1.0) > 4 * 11.5 * 3960 / (2 * math.pi)
