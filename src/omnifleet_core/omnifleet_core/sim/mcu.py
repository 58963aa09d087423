"""A simulated STM32 motor controller on a pseudo-terminal, backed by the plant simulator.

It speaks the protocol of docs/protocol.md exactly like firmware/ does (HELLO/HELLO_ACK, COMMAND in,
STATE out at 100 Hz, the same command watchdog), so the real ``serial_bridge`` opens its pty like a
serial port and runs unchanged. Differences from the hardware, on purpose: the wheel-speed PID is not
simulated (the plant's motor model takes the target as its command, as ``mock_bridge`` does), braking and
coasting both command zero speed, and the pty has no baud-rate limit.

The latch: ENGAGE/RELEASE switch the actuator (LatchState.ACTUATOR_ON); LatchState.ENGAGED is the latch
switch, ``latch_sensor()`` when one is given, else never set (no switch fitted reads open, as on the
board): an armed actuator alone never reports the latch engaged.

Fault injection (``LinkFaults``): per frame and per direction a ``corrupt`` probability (one byte
flipped) and a ``drop`` probability; random ``garbage`` bursts toward the host; and the actions
``outage(s)`` (the link carries nothing), ``vanish(s)`` (the port disappears, then comes back under the
same path, like a USB adapter re-plugged) and ``reboot()`` (counts, clock and sequence restart,
unconfigured). They can also be scheduled from the spec string, e.g.
``corrupt=0.01,drop=0.01,garbage=0.5,outage_at=5,outage_s=0.2,reboot_at=8,vanish_at=12,vanish_s=2``.

Run one on its own: ``python -m omnifleet_core.sim.mcu --link /tmp/robot1.tty --faults corrupt=0.01``.
"""
from __future__ import annotations

import argparse
import dataclasses
import enum
import math
import os
import random
import select
import signal
import sys
import threading
import time
import tty
from dataclasses import dataclass
from typing import Callable

from omnifleet_core.geometry import Pose2D
from omnifleet_core.protocol import (DUTY_SCALE, CommandFrame, Frame, FrameType, HelloAckFrame,
                                     HelloFrame, HelloResult, LatchCommand, LatchState, StateFrame,
                                     StatusFlags, StreamDecoder, encode_frame, seq_newer)
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_core.estimation.measurements import FiducialSighting, GyroSample
from omnifleet_core.sim.contacts import CollisionMonitor
from omnifleet_core.sim.plant import Plant
from omnifleet_core.sim.sensors import FleetSensors

FIRMWARE_VERSION = 0x0100
STATE_PERIOD_S = 0.010
POLL_PERIOD_S = 0.002      # the watchdog's resolution in the simulation


@dataclass
class LinkFaults:
    """What goes wrong on the simulated link. Rates are probabilities per frame, per direction."""

    corrupt: float = 0.0
    drop: float = 0.0
    garbage: float = 0.0            # bursts per second toward the host
    garbage_max_bytes: int = 48
    outage_at: float | None = None  # seconds after start
    outage_s: float = 0.2
    reboot_at: float | None = None
    vanish_at: float | None = None
    vanish_s: float = 2.0

    def __post_init__(self) -> None:
        for name in ('corrupt', 'drop'):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f'serial fault {name} must be a probability in [0, 1], got {value}')
        for name in ('garbage', 'outage_s', 'vanish_s'):
            if getattr(self, name) < 0:
                raise ValueError(f'serial fault {name} must be >= 0, got {getattr(self, name)}')

    @classmethod
    def parse(cls, spec: str) -> 'LinkFaults':
        """Parse ``key=value,key=value`` (keys are the field names); an empty spec means no faults."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        values: dict[str, float | int] = {}
        for item in filter(None, (part.strip() for part in spec.split(','))):
            key, sep, raw = item.partition('=')
            if not sep or key not in known:
                raise ValueError(f'serial fault {item!r}: expected key=value with key one of '
                                 f'{", ".join(known)}')
            try:
                values[key] = int(raw) if key == 'garbage_max_bytes' else float(raw)
            except ValueError as exc:
                raise ValueError(f'serial fault {key}: {raw!r} is not a number') from exc
        return cls(**values)


class WatchdogState(enum.Enum):
    IDLE = 'idle'
    ACTIVE = 'active'
    TIMEOUT = 'timeout'


class CommandWatchdog:
    """The firmware's command watchdog (firmware/src/logic/cmd_watchdog.c) in Python."""

    def __init__(self, timeout_s: float = 0.1):
        self.timeout_s = timeout_s
        self.timeouts = 0
        self.reset()

    def reset(self) -> None:
        self.state = WatchdogState.IDLE
        self.last_seq: int | None = None
        self.last_command_s = 0.0

    def accept(self, seq: int, now_s: float) -> bool:
        if self.last_seq is not None and not seq_newer(seq, self.last_seq):
            return False
        self.last_seq = seq
        self.last_command_s = now_s
        self.state = WatchdogState.ACTIVE
        return True

    def poll(self, now_s: float) -> WatchdogState:
        if self.state is WatchdogState.ACTIVE and now_s - self.last_command_s >= self.timeout_s:
            self.state = WatchdogState.TIMEOUT
            self.timeouts += 1
        return self.state


@dataclass(frozen=True)
class WatchdogFire:
    since_command_s: float      # time from the last accepted command to the watchdog firing
    poll_gap_s: float           # time since the simulation's previous watchdog poll


@dataclass
class McuEvent:
    time_s: float       # time.monotonic()
    kind: str           # 'boot', 'hello', 'command', 'watchdog_timeout', 'outage', 'vanish', ...
    detail: object = None


@dataclass
class McuStats:
    frames_in_raw: int = 0          # complete blocks read from the pty (before fault injection)
    frames_in_dropped: int = 0
    frames_in_corrupted: int = 0
    frames_out: int = 0
    frames_out_dropped: int = 0
    frames_out_corrupted: int = 0
    garbage_bursts: int = 0
    commands_applied: int = 0
    bytes_in: int = 0               # read from the host (before fault injection)
    bytes_out: int = 0              # written toward the host


class SimulatedMcu:
    """One simulated motor controller. ``start()`` it, give ``port`` to the bridge, ``stop()`` it."""

    def __init__(self, plant: Plant | None = None, faults: LinkFaults | None = None, seed: int = 0,
                 link_path: str | None = None, params: RobotParams = DEFAULT_ROBOT,
                 latch_sensor: Callable[[], bool] | None = None, record_events: bool = True,
                 contacts: CollisionMonitor | None = None):
        self.plant = plant if plant is not None else Plant(Pose2D(), 'ideal', seed=seed, params=params)
        self.params = params
        self.faults = faults or LinkFaults()
        self.seed = seed
        self._garbage_rng = random.Random(f'{seed}/garbage')
        self._next_garbage_s: float | None = None
        self._out_index = 0                      # frames the MCU tried to send, for their fates
        self.link_path = link_path
        self.latch_sensor = latch_sensor
        self.record_events = record_events
        # The robot against the map (sim/contacts.py): its collisions since take_collisions().
        self.contacts = contacts
        self._collisions: list = []
        self.device_id = 0x51000000 | (seed & 0xFFFFFF)
        self.stats = McuStats()
        self.events: list[McuEvent] = []
        self.applied: list[CommandFrame] = []    # every COMMAND the MCU acted on
        self.applied_s: list[float] = []         # and when (time.monotonic())
        self.genuine: set[tuple] = set()         # every COMMAND the host really sent (pre-fault)
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._running = False
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ''
        self._outage_until = 0.0
        self._last_poll_s = time.monotonic()
        self._vanished_until: float | None = None
        self._counts_per_rad = params.counts_per_rev / (2.0 * math.pi)
        # The gyro as the plant's sensor model has it (bias, noise per the noise profile).
        self._sensors = FleetSensors(self.plant.fleet, seed=seed, encoder_rate_hz=0.0)
        self._gyro_samples: list[tuple[float, float]] = []     # (rate [rad/s], period [s])
        self._gyro_rad_s = 0.0
        # Floor-code camera sightings (not part of the MCU: a camera node would publish them). Kept
        # only when collect_fiducials is set; take them with take_fiducials().
        self.collect_fiducials = False
        self._fiducials: list[FiducialSighting] = []
        self._boot(time.monotonic())

    # Lifecycle -----------------------------------------------------------------------------------
    @property
    def pty_name(self) -> str:
        """The current pty's slave device (changes when the port vanished and came back)."""
        return self._slave_name

    @property
    def lock(self) -> threading.RLock:
        """Held by the simulation thread while it steps; hold it to read the plant consistently."""
        return self._lock

    @property
    def port(self) -> str:
        """The path to open: the stable link path if one was given, else the pty's slave name."""
        return self.link_path or self._slave_name

    def start(self) -> 'SimulatedMcu':
        self._open_pty()
        self._running = True
        self._started_s = time.monotonic()
        self._last_step_s = self._started_s
        self._thread = threading.Thread(target=self._run, name='simulated-mcu', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_pty()

    def __enter__(self) -> 'SimulatedMcu':
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)                   # no echo, no line editing: bytes pass unchanged
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        self._in_block = bytearray()
        if self.link_path:
            tmp = f'{self.link_path}.tmp{os.getpid()}'
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self._slave_name, tmp)
            os.replace(tmp, self.link_path)

    def _close_pty(self) -> None:
        if self.link_path and os.path.islink(self.link_path):
            os.unlink(self.link_path)
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    # Fault actions -------------------------------------------------------------------------------
    def outage(self, duration_s: float) -> None:
        """Carry nothing in either direction for ``duration_s`` (bytes sent meanwhile are lost)."""
        with self._lock:
            self._outage_until = time.monotonic() + duration_s
            self._event('outage', duration_s)

    def vanish(self, duration_s: float) -> None:
        """Make the port disappear for ``duration_s``, then reappear under the same link path."""
        with self._lock:
            self._close_pty()
            self._vanished_until = time.monotonic() + duration_s
            self._event('vanish', duration_s)

    def reboot(self) -> None:
        """Reset the MCU: counts, clock and sequence restart; it must be configured again."""
        with self._lock:
            self._boot(time.monotonic())

    def _boot(self, now: float) -> None:
        self.boot_s = now
        self.configured = False
        self.watchdog = CommandWatchdog(0.1)
        self.command: CommandFrame | None = None
        self.tx_seq = 0
        self.decoder = StreamDecoder(accept=[FrameType.HELLO, FrameType.COMMAND])
        self._genuine_decoder = StreamDecoder(accept=[FrameType.HELLO, FrameType.COMMAND])
        self.latch_actuator_on = False
        self._count_base = self._plant_counts()
        self._next_state_s = now
        self.mode = 'stop'
        self.plant.stop()
        self._event('boot')

    # Introspection for tests ---------------------------------------------------------------------
    def counts(self) -> tuple[int, int, int]:
        """The cumulative counts the MCU reports now (since its last boot)."""
        with self._lock:
            c = self._plant_counts()
            return tuple(int(a - b) for a, b in zip(c, self._count_base))

    def take_fiducials(self) -> tuple[list[FiducialSighting], float]:
        """The camera sightings since the last call (times on the plant clock) and the plant time now."""
        with self._lock:
            out, self._fiducials = self._fiducials, []
            return out, self.plant.time_s

    def take_collisions(self) -> list:
        """The collisions (sim/contacts.py) since the last call."""
        with self._lock:
            out, self._collisions = self._collisions, []
            return out

    def events_of(self, kind: str) -> list[McuEvent]:
        return [e for e in self.events if e.kind == kind]

    # The loop ------------------------------------------------------------------------------------
    def _plant_counts(self) -> list[int]:
        return [int(math.floor(float(c))) for c in self.plant.encoder_counts()]

    def _event(self, kind: str, detail: object = None) -> None:
        if self.record_events:
            self.events.append(McuEvent(time.monotonic(), kind, detail))

    def _run(self) -> None:
        while self._running:
            now = time.monotonic()
            with self._lock:
                self._scheduled_faults(now)
                if self._vanished_until is not None:
                    if now >= self._vanished_until:
                        self._vanished_until = None
                        self._open_pty()
                        self._event('reappear')
                    else:
                        self._advance(now)
                        wait = POLL_PERIOD_S
                        self._sleep(wait)
                        continue
                master = self._master
            try:
                readable, _, _ = select.select([master], [], [], POLL_PERIOD_S)
            except (OSError, ValueError):
                readable = []
            now = time.monotonic()
            with self._lock:
                if self._master is None or self._master != master:
                    continue
                if readable:
                    self._read(now)
                self._advance(now)

    def _sleep(self, seconds: float) -> None:
        time.sleep(seconds)

    def _scheduled_faults(self, now: float) -> None:
        t = now - self._started_s
        f = self.faults
        if f.outage_at is not None and t >= f.outage_at:
            f.outage_at = None
            self.outage(f.outage_s)
        if f.reboot_at is not None and t >= f.reboot_at:
            f.reboot_at = None
            self.reboot()
        if f.vanish_at is not None and t >= f.vanish_at and self._vanished_until is None:
            f.vanish_at = None
            self.vanish(f.vanish_s)

    def _read(self, now: float) -> None:
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return          # EIO: no one has the slave open right now
        self.stats.bytes_in += len(data)
        if now < self._outage_until:
            return
        start = 0
        while True:
            end = data.find(0, start)
            if end < 0:
                self._in_block += data[start:]
                return
            block = bytes(self._in_block) + data[start:end + 1]
            self._in_block.clear()
            start = end + 1
            self._receive_block(block, now)

    def _receive_block(self, block: bytes, now: float) -> None:
        self.stats.frames_in_raw += 1
        for frame in self._genuine_decoder.feed(block):
            if isinstance(frame, CommandFrame) and self.record_events:
                self.genuine.add(dataclasses.astuple(frame))
        fate = frame_fate(self.seed, 'in', self.stats.frames_in_raw - 1, self.faults)
        if fate.drop:
            self.stats.frames_in_dropped += 1
            return
        if len(block) > 1 and fate.corrupt:
            self.stats.frames_in_corrupted += 1
            block = _corrupt(block, fate.rng)
        for frame in self.decoder.feed(block):
            self._handle(frame, now)

    def _handle(self, frame: Frame, now: float) -> None:
        if isinstance(frame, HelloFrame):
            ok = _hello_valid(frame)
            if ok:
                self.configured = True
                self.watchdog = CommandWatchdog(frame.command_timeout_ms / 1000.0)
                self.command = None
                self.plant.stop()
            self._event('hello', ok)
            self._send(HelloAckFrame(self._next_seq(), frame.seq, FIRMWARE_VERSION, self.device_id,
                                     HelloResult.OK if ok else HelloResult.REJECTED), now)
        elif isinstance(frame, CommandFrame):
            if not self.configured or not self.watchdog.accept(frame.seq, now):
                return
            self.command = frame
            if self.record_events:
                self.applied.append(frame)
                self.applied_s.append(now)
            self.stats.commands_applied += 1
            if frame.latch is LatchCommand.ENGAGE:
                self.latch_actuator_on = True
            elif frame.latch is LatchCommand.RELEASE:
                self.latch_actuator_on = False
            self._drive(now)

    def _drive(self, now: float) -> None:
        before = self.watchdog.state
        state = self.watchdog.poll(now)
        poll_gap = now - self._last_poll_s
        self._last_poll_s = now
        if state is WatchdogState.TIMEOUT and before is not WatchdogState.TIMEOUT:
            # When it fired, and how long the simulation had not polled before (a busy machine).
            self._event('watchdog_timeout', WatchdogFire(now - self.watchdog.last_command_s, poll_gap))
        cmd = self.command
        if (not self.configured or state is not WatchdogState.ACTIVE or cmd is None or cmd.brake
                or not cmd.enable):
            self.plant.stop()
            self.mode = 'stop'
            return
        scale = 1.0 / self._counts_per_rad
        limit = self.params.max_wheel_speed_rad_s
        wheels = [max(-limit, min(limit, t * scale)) for t in cmd.targets_counts_s]
        if self.contacts is not None:
            wheels = self.contacts.gate(0, wheels)   # not into the rack it touches
        self.plant.command(wheels)
        self.mode = 'run'

    def _advance(self, now: float) -> None:
        dt = now - self._last_step_s
        if dt > 0:
            self._drive(now)
            # The plant follows the MCU's clock exactly (no cap): a thread starved by a busy machine
            # must not make the counts and the gyro describe less time than the frames' timestamps.
            before = self.contacts.snapshot() if self.contacts is not None else None
            self.plant.step(min(dt, 1.0))
            self._last_step_s = now
            if before is not None:
                self._collisions += self.contacts.after_step(before)
            for m in self._sensors.take(0):
                if isinstance(m, GyroSample):
                    self._gyro_samples.append((m.rate_rad_s, m.period_s))
                elif isinstance(m, FiducialSighting) and self.collect_fiducials:
                    self._fiducials.append(m)
        if now >= self._next_state_s:
            if self._gyro_samples:      # the mean rate since the last STATE frame
                angle = sum(rate * period for rate, period in self._gyro_samples)
                self._gyro_rad_s = angle / sum(period for _, period in self._gyro_samples)
                self._gyro_samples.clear()
            self._next_state_s = max(self._next_state_s + STATE_PERIOD_S, now)
            self._send(self._state_frame(now), now)
        if self.faults.garbage > 0:
            # Bursts at Poisson arrival times drawn from their own stream: the same seed gives the
            # same bursts at the same times after boot, however often the loop polls.
            rng = self._garbage_rng
            if self._next_garbage_s is None:
                self._next_garbage_s = self.boot_s + rng.expovariate(self.faults.garbage)
            while now >= self._next_garbage_s:
                self._next_garbage_s += rng.expovariate(self.faults.garbage)
                self.stats.garbage_bursts += 1
                n = rng.randint(1, self.faults.garbage_max_bytes)
                self._write(bytes(rng.randrange(256) for _ in range(n)), now)

    def _state_frame(self, now: float) -> StateFrame:
        counts = self.counts()
        wd = self.watchdog.state
        running = self.mode == 'run'
        status = StatusFlags(0)
        if running:
            status |= StatusFlags.ENABLED
        if self.configured:
            status |= StatusFlags.CONFIGURED
        if wd is WatchdogState.TIMEOUT:
            status |= StatusFlags.CMD_TIMEOUT
        if self.configured and not running and (wd is WatchdogState.TIMEOUT or (self.command and self.command.brake)):
            status |= StatusFlags.BRAKING
        w0 = self.params.no_load_speed_rad_s
        duties = tuple(int(round(max(-1.0, min(1.0, w / w0)) * DUTY_SCALE)) if running else 0
                       for w in self.plant.fleet.commanded[0])
        # The latch input is a switch (firmware: PB4, pulled up, closed by the engaged latch): with
        # no switch fitted it reads open. The actuator's own state is never taken for the sensor.
        sensed = bool(self.latch_sensor()) if self.latch_sensor is not None else False
        latch = (LatchState.ENGAGED if sensed else 0) | (LatchState.ACTUATOR_ON if self.latch_actuator_on else 0)
        mcu_us = int((now - self.boot_s) * 1e6) & 0xFFFFFFFF
        wrap = lambda c: (c + 2**31) % 2**32 - 2**31  # noqa: E731  (int32 wrap like the firmware)
        return StateFrame(self._next_seq(), mcu_us, tuple(wrap(c) for c in counts), duties,
                          max(-32768, min(32767, int(round(self._gyro_rad_s * 1000)))),
                          self.watchdog.last_seq or 0, int(status), self.decoder.counters.frames_bad & 0xFFFF,
                          int(latch))

    def _next_seq(self) -> int:
        seq = self.tx_seq
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        return seq

    def _send(self, frame: Frame, now: float) -> None:
        wire = encode_frame(frame)
        fate = frame_fate(self.seed, 'out', self._out_index, self.faults)
        self._out_index += 1
        if fate.drop:
            self.stats.frames_out_dropped += 1
            return
        if fate.corrupt:
            self.stats.frames_out_corrupted += 1
            wire = _corrupt(wire, fate.rng)
        self.stats.frames_out += 1
        self._write(wire, now)

    def _write(self, data: bytes, now: float) -> None:
        if self._master is None or now < self._outage_until:
            return
        try:
            self.stats.bytes_out += os.write(self._master, data)
        except (BlockingIOError, InterruptedError, OSError):
            pass        # nobody reading (buffer full) or the port is gone: the bytes are lost


@dataclass
class FrameFate:
    """What the simulated link does to one frame: drop it, corrupt it (with ``rng``), or neither."""

    drop: bool
    corrupt: bool
    rng: random.Random


def frame_fate(seed: int, direction: str, index: int, faults: LinkFaults) -> FrameFate:
    """The fate of frame number ``index`` (0-based) in ``direction`` ('in' toward the MCU, 'out' toward
    the host), decided by the seed and the index alone, so that a run's faults do not depend on timing."""
    rng = random.Random(f'{seed}/{direction}/{index}')
    drop = rng.random() < faults.drop
    corrupt = rng.random() < faults.corrupt
    return FrameFate(drop, corrupt, rng)


def _corrupt(wire: bytes, rng: random.Random) -> bytes:
    """Flip one random bit pattern in one byte other than the final delimiter."""
    data = bytearray(wire)
    pos = rng.randrange(len(data) - 1) if len(data) > 1 else 0
    data[pos] ^= rng.randrange(1, 256)
    return bytes(data)


def _hello_valid(h: HelloFrame) -> bool:
    gains = (h.kp, h.ki, h.kd, h.feedforward)
    return (all(math.isfinite(g) and g >= 0 for g in gains) and math.isfinite(h.max_speed_counts_s)
            and 0 < h.max_speed_counts_s <= 32767 and 10 <= h.command_timeout_ms <= 1000)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description='Run a simulated STM32 motor controller on a pty.')
    parser.add_argument('--link', help='create this symlink to the pty (a stable port path)')
    parser.add_argument('--faults', default='', help='fault spec, e.g. corrupt=0.01,drop=0.01,garbage=0.5')
    parser.add_argument('--profile', default='ideal', help='plant noise profile')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--x', type=float, default=0.0, help='initial x [m] (map frame)')
    parser.add_argument('--y', type=float, default=0.0, help='initial y [m]')
    parser.add_argument('--theta', type=float, default=0.0, help='initial heading [rad]')
    args = parser.parse_args(argv)
    try:
        faults = LinkFaults.parse(args.faults)
    except ValueError as exc:
        parser.error(str(exc))
    plant = Plant(Pose2D(args.x, args.y, args.theta), args.profile, seed=args.seed)
    mcu = SimulatedMcu(plant, faults, seed=args.seed, link_path=args.link, record_events=False)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    mcu.start()
    print(f'simulated MCU on {mcu.port}', flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        mcu.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
