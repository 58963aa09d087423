"""The simulated STM32 on its own: handshake rules, command gating, fault spec parsing."""
from __future__ import annotations

import os
import time

import pytest
import serial

from omnifleet_core.protocol import (CommandFrame, FrameType, HelloAckFrame, HelloFrame, HelloResult,
                                     StateFrame, StatusFlags, StreamDecoder, encode_frame)
from omnifleet_core.sim.mcu import UART_BYTE_US, LinkFaults, SimulatedMcu, frame_fate


def _exchange(port, frames, seconds, until=None):
    """Send frames, collect what comes back for ``seconds``, or until ``until(frames_so_far)`` holds
    (then at most 15 s: the simulated MCU is a thread on a shared machine; at load 30 the 3 s this
    waited before did not cover the reboot's first STATE)."""
    dec = StreamDecoder(accept=[FrameType.STATE, FrameType.HELLO_ACK])
    out = []
    end = time.monotonic() + (15.0 if until else seconds)
    for f in frames:
        port.write(encode_frame(f))
    while time.monotonic() < end:
        out += dec.feed(port.read(max(1, port.in_waiting)))
        if until is not None and until(out):
            break
    return out


def _has_ack(out):
    return any(isinstance(f, HelloAckFrame) for f in out)


def _last_state(out, pred=lambda s: True):
    states = [f for f in out if isinstance(f, StateFrame) and pred(f)]
    return states[-1] if states else None


def test_handshake_gating_and_reboot(tmp_path):
    with SimulatedMcu(link_path=str(tmp_path / 'tty'), seed=1) as mcu:
        assert os.path.islink(mcu.port)
        with serial.Serial(mcu.port, 115200, timeout=0.01) as port:
            # Before any HELLO a command does nothing.
            out = _exchange(port, [CommandFrame(1, (3000, 3000, 3000))], 0.3)
            states = [f for f in out if isinstance(f, StateFrame)]
            rate = (len(states) - 1) / ((states[-1].mcu_time_us - states[0].mcu_time_us) * 1e-6)
            # 100 Hz on the MCU clock; a starved simulation thread (loaded machine) sends fewer, never more.
            assert 20 <= rate <= 110, rate
            assert not states[-1].status & StatusFlags.CONFIGURED and mcu.counts() == (0, 0, 0)
            bad = HelloFrame(2, 1e-4, 1e-3, 0.0, 1 / 7260, 6000.0, command_timeout_ms=5)
            out = _exchange(port, [bad], 0, until=_has_ack)
            acks = [f for f in out if isinstance(f, HelloAckFrame)]
            assert acks and acks[0].acked_seq == 2 and acks[0].result is HelloResult.REJECTED
            good = HelloFrame(3, 1e-4, 1e-3, 0.0, 1 / 7260, 6000.0, command_timeout_ms=100)
            cmds = [CommandFrame(4 + i, (2000, 2000, 2000)) for i in range(3)]
            out = _exchange(port, [good, *cmds], 0, until=_has_ack)
            acks = [f for f in out if isinstance(f, HelloAckFrame)]
            assert acks[0].result is HelloResult.OK and acks[0].acked_seq == 3
            driving = lambda s: s.last_command_seq == 7 and min(s.counts) > 30 and s.status & StatusFlags.ENABLED  # noqa: E731
            out = _exchange(port, [CommandFrame(7, (2000, 2000, 2000))], 0, until=lambda o: _last_state(o, driving))
            last = _last_state(out, driving)
            assert last.status & StatusFlags.ENABLED and last.last_command_seq == 7
            assert all(c > 30 for c in last.counts) and all(d > 0 for d in last.duties)
            # A replayed (old) command is ignored.
            before, seen = len(mcu.applied), mcu.stats.frames_in_raw
            _exchange(port, [CommandFrame(5, (9, 9, 9))], 0, until=lambda _o: mcu.stats.frames_in_raw > seen)
            assert mcu.stats.frames_in_raw > seen and len(mcu.applied) == before
            # Without commands the watchdog brakes and latches.
            out = _exchange(port, [], 0, until=lambda o: _last_state(o, lambda s: s.status & StatusFlags.CMD_TIMEOUT))
            last = _last_state(out)
            assert last.status & StatusFlags.CMD_TIMEOUT and last.status & StatusFlags.BRAKING
            # The braked motors run down (the motor model's lag) before the reset, so that its counts
            # restart at exactly zero.
            out = _exchange(port, [], 0, until=lambda o: max(abs(w) for w in mcu.plant.wheel_speeds) < 1e-4)
            t_before = _last_state(out).mcu_time_us
            mcu.reboot()        # the clock restarts: the first STATE with an earlier time is after it
            out = _exchange(port, [], 0, until=lambda o: _last_state(o, lambda s: s.mcu_time_us < t_before))
            last = _last_state(out)
            assert not last.status & StatusFlags.CONFIGURED and last.counts == (0, 0, 0)
            assert last.seq < 10


def test_fault_spec_parsing():
    f = LinkFaults.parse('corrupt=0.01, drop=0.02,garbage=1,outage_at=3,outage_s=0.2')
    assert (f.corrupt, f.drop, f.garbage, f.outage_at, f.outage_s) == (0.01, 0.02, 1.0, 3.0, 0.2)
    assert LinkFaults.parse('') == LinkFaults()
    with pytest.raises(ValueError, match='corrupt'):
        LinkFaults.parse('corrupt=2')
    with pytest.raises(ValueError, match='key one of'):
        LinkFaults.parse('noise=1')
    with pytest.raises(ValueError, match='not a number'):
        LinkFaults.parse('drop=lots')


def test_a_frames_fate_depends_on_the_seed_and_its_index_only():
    faults = LinkFaults(corrupt=0.05, drop=0.1)
    fates = [frame_fate(3, 'out', k, faults) for k in range(4000)]
    again = [frame_fate(3, 'out', k, faults) for k in reversed(range(4000))][::-1]
    assert [(f.drop, f.corrupt) for f in fates] == [(f.drop, f.corrupt) for f in again]
    drops = sum(f.drop for f in fates) / len(fates)
    corrupts = sum(f.corrupt for f in fates) / len(fates)
    assert 0.08 < drops < 0.12 and 0.035 < corrupts < 0.065, (drops, corrupts)
    other = [frame_fate(3, 'in', k, faults).drop for k in range(4000)]
    assert other != [f.drop for f in fates]     # the two directions draw independently
    none = LinkFaults()
    assert not any(frame_fate(3, 'in', k, none).drop or frame_fate(3, 'in', k, none).corrupt
                   for k in range(1000))


@pytest.mark.parametrize('switch', [None, 'open', 'closed'])
def test_latch_engaged_is_the_switch_never_the_actuator(tmp_path, switch):
    """ENGAGE switches the actuator on; ENGAGED is reported only when a latch switch is fitted and
    closed (an absent switch reads open, as the board's pulled-up input does)."""
    from omnifleet_core.protocol import LatchCommand, LatchState
    sensor = None if switch is None else (lambda: switch == 'closed')
    with SimulatedMcu(link_path=str(tmp_path / 'tty'), seed=2, latch_sensor=sensor) as mcu:
        with serial.Serial(mcu.port, 115200, timeout=0.01) as port:
            hello = HelloFrame(1, 1e-4, 1e-3, 0.0, 1 / 7260, 6000.0, command_timeout_ms=100)
            _exchange(port, [hello], 0, until=_has_ack)
            engage = CommandFrame(2, (0, 0, 0), latch=LatchCommand.ENGAGE)
            out = _exchange(port, [engage], 0, until=lambda o: _last_state(
                o, lambda s: s.last_command_seq == 2 and s.latch & LatchState.ACTUATOR_ON))
            last = _last_state(out, lambda s: s.last_command_seq == 2)
            assert last is not None and last.latch & LatchState.ACTUATOR_ON and mcu.latch_actuator_on
            assert bool(last.latch & LatchState.ENGAGED) is (switch == 'closed'), (switch, last.latch)


def test_a_robot_driven_into_a_rack_through_the_mcu_stops_there(tmp_path):
    # The --sim-serial path: the MCU's plant against the map (sim/contacts.py). robot at (0.75, 0.25)
    # facing +y, driven forward into rack cell (1, 1) of the warehouse (y from 0.5).
    import math

    from omnifleet_core.fleet.scenario import DEFAULT_MAP
    from omnifleet_core.geometry import Pose2D
    from omnifleet_core.kinematics import inverse_kinematics
    from omnifleet_core.planning.grid import load_map
    from omnifleet_core.sim.contacts import ContactKind
    from omnifleet_core.sim.plant import Plant

    plant = Plant(Pose2D(0.75, 0.25, math.pi / 2), 'ideal_motor')      # the firmware's PID needs a motor lag
    counts_per_rad = 3960 / (2 * math.pi)
    targets = tuple(int(w * counts_per_rad) for w in inverse_kinematics(0.2, 0.0, 0.0))
    with SimulatedMcu(plant, link_path=str(tmp_path / 'tty'), seed=1, grid=load_map(DEFAULT_MAP)) as mcu:
        with serial.Serial(mcu.port, 115200, timeout=0.01) as port:
            good = HelloFrame(1, 1e-4, 1e-3, 0.0, 1 / 7260, 6000.0, command_timeout_ms=200)
            _exchange(port, [good], 0, until=_has_ack)
            # Keep commanding it forward until 1 s after the contact (it must stay at the rack).
            end, hit_s, seq = time.monotonic() + 30.0, None, 2
            while time.monotonic() < end and (hit_s is None or time.monotonic() < hit_s + 1.0):
                _exchange(port, [CommandFrame(seq, targets)], 0.05)
                seq += 1
                if hit_s is None and mcu.world.contacts.collisions:
                    hit_s = time.monotonic()
            [hit] = mcu.world.take_collisions()
            with mcu.lock:
                pose = plant.true_pose()
    assert hit.kind is ContactKind.OBSTACLE and hit.cell == (1, 1)
    # (x: the wheel PIDs' transients against the motor lag steer it by a fraction of a millimetre)
    assert abs(pose.y - 0.35) < 1e-6 and abs(pose.x - 0.75) < 1e-3, pose


def test_uart_pacing_sends_at_115200_baud_through_a_256_byte_queue(tmp_path):
    mcu = SimulatedMcu(seed=2, uart_pacing=True)
    mcu._open_pty()         # no simulation thread: the line is driven by hand on the MCU clock
    try:
        fd = os.open(mcu.pty_name, os.O_RDONLY | os.O_NONBLOCK)
        frame = bytes(range(1, 39)) + b'\x00'           # a STATE frame's 39 wire bytes
        mcu._send(frame, 1000)
        mcu._flush_tx(1000 + 5 * UART_BYTE_US + 1)      # 10 bit times per byte (86.8 us): 5 bytes are out
        assert os.read(fd, 100) == frame[:5]
        for k in range(5):                              # 6 frames fit (234 bytes), the 7th would not
            mcu._send(frame, 1000)
        assert mcu.stats.frames_out == 6
        mcu._send(frame, 1000)
        assert mcu.stats.frames_out == 6, 'a frame that does not fit the queue must be dropped'
        mcu._flush_tx(1000 + 6 * 39 * UART_BYTE_US + 1)
        assert os.read(fd, 1000) == frame[5:] + frame * 5
        os.close(fd)
    finally:
        mcu._close_pty()


def test_the_command_line_mcu_ends_on_signals_sent_in_a_tight_loop(tmp_path):
    """`python3 -m omnifleet_core.sim.mcu` ends promptly on SIGINT/SIGTERM however they land (its
    handlers once called Event.set() while the main thread waited on that Event: a hang)."""
    import signal
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, '-m', 'omnifleet_core.sim.mcu', '--link',
                             str(tmp_path / 'mcu.tty')], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith('simulated MCU on'), 'no start line'
        for k in range(200):
            if proc.poll() is not None:
                break
            proc.send_signal(signal.SIGINT if k % 2 else signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
