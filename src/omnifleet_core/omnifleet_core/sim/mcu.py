"""A simulated STM32 motor controller on a pseudo-terminal, running the firmware's own logic.

Everything the board's logic does is the C of ``firmware/src/logic/``, loaded from its host build
(``sim/firmware_logic.py``; ``make -C firmware host-lib``): frame decoding and encoding, HELLO
validation, the controller state machine, the command watchdog at 1 kHz, the 16-bit counter extension,
the per-wheel PID at 100 Hz on the simulated encoder counts, and the STATE frame with its status bits.
This module is only what ``firmware/src/hw/`` is on the board: the UART bytes to and from the pty, the
motors and encoders (the plant, driven by the PID's duty), the gyro, the latch sensor input, the reset
(power-on or IWDG), and the main loop's timing, on the simulation clock: the MCU clock is the time since
boot, the logic is polled at every millisecond and stepped every 10 ms of it, so the board's periods
hold however the thread is scheduled (a starved thread catches up in order). So the real
bridge (its serial driver) opens the pty like a serial port and runs against the firmware it will run against
on the robot. On purpose unlike the board: braking and coasting both put zero duty on the motor model
(a first-order lag, see plant.py), and the pty carries bytes at once unless ``uart_pacing`` is set
(then each byte takes the 86.8 us of 115200 8N1 each way, through a 256-byte transmit queue that drops
a frame which does not fit, like board_uart_write).

The latch: ENGAGE/RELEASE switch the actuator (LatchState.ACTUATOR_ON, the firmware's output);
LatchState.ENGAGED is the latch switch: ``latch_sensor()`` when one is given, else the world's latch
of this robot (closed while it holds the robot it faces, sim/world.py): an armed actuator alone never
reports the latch engaged. The actuator arms the world's latch of this robot, and releases it.

The board drives one robot of a simulated world (sim/world.py: ``SimWorld``, its robot ``index``):
its duties go to that robot's motors, its encoders and gyro are that robot's, the latch actuator arms
that robot's latch and the latch switch reads whether it holds the robot it faces, so a board's robot
docks, collides and is seen like any other robot of the world. Without a world it gets one of its own
(one robot: ``plant``, ``grid`` the map it collides with). Every board of a world runs in one thread
(``BoardLoop``), which steps the world to each board's control step, in time order, before that step
reads the encoders and sets the duties; an output change between control steps (a command's enable or
brake, the watchdog braking) takes effect when the world gets there, at most one control period
(10 ms) late when another board's change moved the world on first.

The wheel PID needs a motor with lag to control: a plant whose noise profile has no motor time
constant (``ideal``) is refused; ``ideal_motor`` is the ideal drive with the nominal motor lag.

Fault injection (``LinkFaults``): per frame and per direction a ``corrupt`` probability (one byte
flipped) and a ``drop`` probability; random ``garbage`` bursts toward the host; and the actions
``outage(s)`` (the link carries nothing), ``vanish(s)`` (the port disappears, then comes back under the
same path, like a USB adapter re-plugged), ``reboot()`` (a reset: counts, clock and sequence restart,
unconfigured) and ``hang()`` (the main loop stops: outputs frozen, nothing sent, until the independent
watchdog resets the MCU about 100 ms later and its STATE frames report RESET_IWDG). They can also be
scheduled from the spec string, e.g.
``corrupt=0.01,drop=0.01,garbage=0.5,outage_at=5,outage_s=0.2,reboot_at=8,vanish_at=12,vanish_s=2``.

Run one on its own: ``python -m omnifleet_core.sim.mcu --link /tmp/robot1.tty --faults corrupt=0.01``.
"""
from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import os
import random
import select
import signal
import sys
import time
import tty
from dataclasses import dataclass
from typing import Callable

from omnifleet_core.fair_lock import FairLock
from omnifleet_core.geometry import Pose2D
from omnifleet_core.loop_thread import LoopThread
from omnifleet_core.protocol import CommandFrame, FrameType, LatchCommand, StreamDecoder
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_core.sim import firmware_logic
from omnifleet_core.sim.firmware_logic import DRIVE_RUN, FRAME_COMMAND, FRAME_HELLO, WD_TIMEOUT, FirmwareBoard
from omnifleet_core.sim.plant import Plant
from omnifleet_core.sim.world import SimWorld

# The board's periods (firmware/src/hw/main.c, board.c), on the MCU clock [us].
TICK_US = 1000              # SysTick: the command watchdog and drive mode
CONTROL_PERIOD_US = 10000   # 100 Hz: encoders, PIDs, gyro, STATE frame
IWDG_TIMEOUT_US = 100000    # the independent watchdog (board_iwdg_start)
UART_BYTE_US = 10 / 115200 * 1e6    # 8N1: 10 bit times per byte
UART_TX_QUEUE = 255         # board_uart_write's ring holds TX_SIZE - 1 bytes
LOOP_WAIT_S = 0.002         # how long the simulation thread waits for pty bytes between steps
MAX_STEP_US = 250_000        # the most MCU time one wake-up simulates (see BoardLoop.advance)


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
                 firmware: str | os.PathLike | None = None, uart_pacing: bool = False,
                 world: SimWorld | None = None, index: int = 0, grid=None):
        """``world`` and ``index``: the robot of a shared world this board drives (its ``plant``
        is then None); without them the board has a world of its own, of ``plant`` (default: one
        robot at the origin, ``ideal_motor``) against ``grid``."""
        if world is None:
            self.plant = plant if plant is not None else Plant(Pose2D(), 'ideal_motor', seed=seed,
                                                               params=params)
            world = SimWorld(plant=self.plant.fleet, seed=seed, grid=grid)
            self._own_loop = True
        else:
            self.plant = None
            self._own_loop = False
        self.world = world
        self.index = index
        profile = world.plant.profile
        if profile.motor_time_constant_s <= 0:
            raise ValueError(f'SimulatedMcu: noise profile {profile.name!r} has no motor lag '
                             f'(motor_time_constant_s 0): the firmware\'s wheel PID cannot control a motor '
                             f'that follows its duty at once; use e.g. \'ideal_motor\' or \'realistic\'')
        self.params = params
        self.faults = faults or LinkFaults()
        self.seed = seed
        self.firmware = firmware_logic.library_path(firmware)
        firmware_logic.load_library(self.firmware)      # fail here, clearly, if it is not built
        self.uart_pacing = uart_pacing
        self._garbage_rng = random.Random(f'{seed}/garbage')
        self._next_garbage_us: float | None = None
        self._out_index = 0                      # frames the MCU tried to send, for their fates
        self.link_path = link_path
        # The latch switch: the world's latch of this robot, unless a test wires its own.
        self.latch_sensor = latch_sensor if latch_sensor is not None else (
            lambda: world.latch_engaged(index))
        self.record_events = record_events
        self.device_id = 0x51000000 | (seed & 0xFFFFFF)
        self.gyro_ok = True                      # False: the gyro does not answer (GYRO_FAULT)
        self.stats = McuStats()
        self.events: list[McuEvent] = []
        self.applied: list[CommandFrame] = []    # every COMMAND the firmware acted on
        self.applied_s: list[float] = []         # and when (time.monotonic(), mapped from the MCU clock)
        self.applied_us: list[int] = []          # and when on the MCU clock (us since its boot)
        self.genuine: set[tuple] = set()         # every COMMAND the host really sent (pre-fault)
        self._lock = world.lock
        self._loop: BoardLoop | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ''
        self._outage_us = (0.0, 0.0)             # the line carries nothing in [start, end) MCU time [us]
        self._offset_s = time.monotonic()        # time.monotonic() at MCU time 0 (set again by _boot)
        self._last_wake_s = time.monotonic()
        self._vanished_until: float | None = None
        self._hung_until_us: int | None = None
        self._gyro_rad_s = 0.0          # the gyro's last mean rate (the world's sensor model)
        self._boot(time.monotonic(), by_iwdg=False)

    # Lifecycle -----------------------------------------------------------------------------------
    @property
    def pty_name(self) -> str:
        """The current pty's slave device (changes when the port vanished and came back)."""
        return self._slave_name

    @property
    def lock(self) -> FairLock:
        """The world's lock, held by the simulation thread while it steps; hold it to read the
        plant consistently."""
        return self._lock

    @property
    def port(self) -> str:
        """The path to open: the stable link path if one was given, else the pty's slave name."""
        return self.link_path or self._slave_name

    def start(self) -> 'SimulatedMcu':
        """Open the pty and run the board (in a loop of its own, for a board with its own world;
        a shared world's boards are started together by their ``BoardLoop``)."""
        if not self._own_loop:
            raise RuntimeError('SimulatedMcu.start: a board of a shared world runs in its BoardLoop')
        self._loop = BoardLoop(self.world, [self]).start()
        return self

    def stop(self) -> None:
        if self._loop is not None:
            self._loop.stop()
            self._loop = None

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
        """Carry nothing in either direction for ``duration_s`` from now, on the MCU's clock (bytes
        sent meanwhile are lost). On the MCU's clock, not the wall clock: a starved simulation thread
        that woke after the outage would otherwise see none of it, and bytes the host wrote before it
        but the thread read during it would be lost."""
        with self._lock:
            start_us = self._mcu_us(time.monotonic())
            self._outage_us = (start_us, start_us + duration_s * 1e6)
            self._event('outage', duration_s)

    def vanish(self, duration_s: float) -> None:
        """Make the port disappear for ``duration_s``, then reappear under the same link path."""
        with self._lock:
            self._close_pty()
            self._vanished_until = time.monotonic() + duration_s
            self._event('vanish', duration_s)

    def reboot(self, by_iwdg: bool = False) -> None:
        """Reset the MCU: counts, clock and sequence restart; it must be configured again. ``by_iwdg``:
        the reset flags say the independent watchdog did it (STATE reports RESET_IWDG)."""
        with self._lock:
            self._advance(time.monotonic())
            self._boot(time.monotonic(), by_iwdg)

    def hang(self) -> None:
        """Stop the main loop (a firmware hang): the pins keep their last outputs, nothing is read or
        sent, the independent watchdog is no longer kicked and resets the MCU ``IWDG_TIMEOUT_US`` later."""
        with self._lock:
            self._advance(time.monotonic())
            self._hung_until_us = self._clock_us + IWDG_TIMEOUT_US
            self._event('hang')

    def _boot(self, now: float, by_iwdg: bool) -> None:
        # An outage of the line goes on across the reboot: its rest, on the new clock.
        rest_us = max(0.0, self._outage_us[1] - max(self._mcu_us(now), self._outage_us[0]))
        self._outage_us = (0.0, rest_us)
        self.boot_s = now
        self._offset_s = now                     # time.monotonic() at MCU time 0 (BoardLoop shifts it)
        self._clock_us = 0                       # the MCU clock: us since boot (as far as simulated)
        self._next_tick_us = TICK_US
        self._last_control_us = 0
        self._hung_until_us = None
        self._rx: collections.deque[tuple[float, bytes]] = collections.deque()   # (due us, bytes)
        self._tx: collections.deque[tuple[float, bytes]] = collections.deque()
        self._tx_line_free_us = 0.0
        self._next_garbage_us = None
        self._genuine_decoder = StreamDecoder(accept=[FrameType.HELLO, FrameType.COMMAND])
        self._count_base = self._plant_counts()
        self.board = FirmwareBoard(self.device_id, self._raw_counts(), by_iwdg, self.firmware)
        self._outputs = self.board.outputs()
        self._wd_state = self.board.watchdog().state
        self._apply_outputs()
        self._event('boot', 'iwdg' if by_iwdg else 'power-on')

    # Introspection for tests ---------------------------------------------------------------------
    def counts(self) -> tuple[int, int, int]:
        """The cumulative encoder counts since the last boot (what the firmware extends)."""
        with self._lock:
            c = self._plant_counts()
            return tuple(int(a - b) for a, b in zip(c, self._count_base))

    @property
    def mcu_time_us(self) -> int:
        """The MCU clock (us since the last boot) as far as the simulation has run it."""
        return self._clock_us

    @property
    def configured(self) -> bool:
        return self.board.configured

    @property
    def latch_actuator_on(self) -> bool:
        """The latch actuator output (PB3) as the firmware drives it."""
        return self._outputs[2]

    @property
    def mode(self) -> str:
        """The drive mode the firmware puts on the motor driver: 'coast', 'run' or 'brake'."""
        return ('coast', 'run', 'brake')[self._outputs[0]]

    def events_of(self, kind: str) -> list[McuEvent]:
        return [e for e in self.events if e.kind == kind]

    # The hardware around the logic ---------------------------------------------------------------
    def _plant_counts(self) -> list[int]:
        return [int(math.floor(float(c))) for c in self.world.plant.encoder_counts(self.index)]

    def _raw_counts(self) -> tuple[int, int, int]:
        """The three 16-bit timer counters (TIM2/3/4 in encoder mode)."""
        return tuple((a - b) & 0xFFFF for a, b in zip(self._plant_counts(), self._count_base))

    def _world_s(self, t_us: float) -> float:
        """The world's plant time at MCU time ``t_us``."""
        return self._offset_s + t_us * 1e-6 - self.world.clock_offset_s

    def _us_at(self, world_s: float) -> int:
        """The MCU time [us] at the world's plant time ``world_s``."""
        return int(math.floor((world_s + self.world.clock_offset_s - self._offset_s) * 1e6))

    def _next_step_us(self) -> int:
        """When this board next touches the world: its next control step, or its IWDG reset."""
        if self._hung_until_us is not None:
            return self._hung_until_us
        return self._last_control_us + CONTROL_PERIOD_US

    def _plant_to(self, t_us: int) -> None:
        """The world (with the outputs on the pins now) up to MCU time ``t_us`` (nothing when another
        board's step took it there already)."""
        self.world.step_to(self._world_s(t_us))

    def _apply_outputs(self) -> None:
        """board_apply_outputs: the duty to the motor model (zero unless running), the latch pin."""
        mode, duty, latch_on = self._outputs
        self.world.drive(self.index, duty if mode == DRIVE_RUN else (0.0, 0.0, 0.0))
        self.world.set_latch(self.index, bool(latch_on))

    def _outputs_changed(self, t_us: int) -> None:
        out = self.board.outputs()
        if out != self._outputs:
            self._plant_to(t_us)         # the old outputs held until now
            self._outputs = out
            self._apply_outputs()

    def _gyro_mrad_s(self) -> int:
        mean = self.world.sensors.take_gyro_mean(self.index)   # since the last STATE frame
        if mean is not None:
            self._gyro_rad_s = mean[0]
        return int(round(self._gyro_rad_s * 1000))

    def _latch_sensed(self) -> bool:
        # The latch input is a switch (firmware: PB4, pulled up, closed by the engaged latch): with
        # no switch fitted it reads open. The actuator's own state is never taken for the sensor.
        return bool(self.latch_sensor()) if self.latch_sensor is not None else False

    def _event(self, kind: str, detail: object = None, t_us: float | None = None) -> None:
        if self.record_events:
            t = time.monotonic() if t_us is None else self._monotonic(t_us)
            self.events.append(McuEvent(t, kind, detail))

    # The main loop (run by BoardLoop) -------------------------------------------------------------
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

    def _mcu_us(self, now: float) -> int:
        return int((now - self._offset_s) * 1e6)

    def _monotonic(self, t_us: float) -> float:
        return self._offset_s + t_us * 1e-6

    def _read(self, now: float) -> None:
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return          # EIO: no one has the slave open right now
        self.stats.bytes_in += len(data)
        # When the bytes came in is known only to within the thread's sleep (a few ms; on a loaded
        # machine, a starved thread, much longer): the frames are spread over it, so that a host that
        # wrote every 20 ms is seen writing every 20 ms, not in one burst after a silence the board's
        # watchdog would have stopped the motors for.
        raw = []
        start = 0
        while True:
            end = data.find(0, start)
            if end < 0:
                self._in_block += data[start:]
                break
            raw.append(bytes(self._in_block) + data[start:end + 1])
            self._in_block.clear()
            start = end + 1
        span = min(max(self._mcu_us(now) - self._clock_us, 0), MAX_STEP_US)
        for i, block in enumerate(raw):
            due = self._clock_us + span * (i + 1) / len(raw)
            if self._in_outage(due):
                continue                # the line carried nothing then
            # Frame by frame through the fault injection (the board sees what the faulty line carries).
            block = self._line_in(block)
            if block:
                self._rx.append((due, block))

    def _in_outage(self, t_us: float) -> bool:
        return self._outage_us[0] <= t_us < self._outage_us[1]

    def _line_in(self, block: bytes) -> bytes:
        """One block from the host through the simulated line: dropped, corrupted or intact."""
        self.stats.frames_in_raw += 1
        for frame in self._genuine_decoder.feed(block):
            if isinstance(frame, CommandFrame) and self.record_events:
                self.genuine.add(dataclasses.astuple(frame))
        fate = frame_fate(self.seed, 'in', self.stats.frames_in_raw - 1, self.faults)
        if fate.drop:
            self.stats.frames_in_dropped += 1
            return b''
        if len(block) > 1 and fate.corrupt:
            self.stats.frames_in_corrupted += 1
            block = _corrupt(block, fate.rng)
        return block

    def _advance(self, now: float) -> None:
        """Run the board up to ``now`` (time.monotonic())."""
        gap_s = now - self._last_wake_s
        self._last_wake_s = now
        self._run_to(self._mcu_us(now), gap_s)

    def _run_to(self, target: int, gap_s: float = 0.0) -> None:
        """Run the board up to MCU time ``target``: received bytes, 1 kHz ticks and 100 Hz control
        steps in MCU time order, then the transmit line and the garbage injection. ``gap_s``: how long
        the simulation thread slept before this wake-up (reported with a watchdog timeout)."""
        while True:
            rx_due = self._rx_due()
            t = min(self._next_tick_us, rx_due)
            if t > target:
                break
            self._clock_us = int(t)
            if self._hung_until_us is not None:
                if t >= self._hung_until_us:
                    hung = self._hung_until_us
                    self._plant_to(hung)
                    self._boot(self._monotonic(hung), by_iwdg=True)
                    return self._run_to(target - hung, gap_s)     # the new clock starts at the reset
                self._rx.clear()                 # a hung loop reads nothing (the DMA ring overruns)
                self._next_tick_us += TICK_US
                continue
            if rx_due <= self._next_tick_us:
                self._receive(self._rx.popleft()[1], int(rx_due))
                continue
            # The plain 1 kHz polls before the next control step or received byte run in one call.
            control_us = self._last_control_us + CONTROL_PERIOD_US
            last_us = min(control_us - TICK_US, rx_due - 1, target)   # (a byte due at a poll's time: first)
            n = int((last_us - self._next_tick_us) // TICK_US) + 1 if last_us >= self._next_tick_us else 0
            if n > 0:
                done, mode, wd_state = self.board.poll_ms(self._next_tick_us, n)
                t_us = self._next_tick_us + (done - 1) * TICK_US
                self._next_tick_us += done * TICK_US
                self._clock_us = t_us
                self._after_poll(t_us, mode, wd_state, gap_s)
            else:
                self._tick(self._next_tick_us, gap_s)
                self._next_tick_us += TICK_US
        self._clock_us = max(self._clock_us, target)
        # The plant is stepped at each control step and output change (100 Hz): enough for the
        # encoders and the truth (at most 10 ms behind), and a fifth of the cost of every wake-up.
        self._flush_tx(target)
        self._garbage(target)

    def _rx_due(self) -> float:
        if not self._rx:
            return math.inf
        due, block = self._rx[0]
        if not self.uart_pacing:
            return due
        # 115200 8N1: the byte is in the board's buffer when its stop bit ends.
        return max(due, self._clock_us) + UART_BYTE_US

    def _receive(self, data: bytes, t_us: int) -> None:
        if self.uart_pacing and len(data) > 1:
            self._rx.appendleft((t_us, data[1:]))        # the rest follows byte by byte
            data = data[:1]
        for r in self.board.receive(data, t_us):
            if r.reply is not None:
                self._send(r.reply, t_us)
            if r.type == FRAME_HELLO:
                self._event('hello', r.hello_ok, t_us)
                self._wd_state = self.board.watchdog().state
            elif r.type == FRAME_COMMAND and r.applied:
                self.stats.commands_applied += 1
                if self.record_events:
                    targets, enable, brake, latch = self.board.command()
                    self.applied.append(CommandFrame(r.seq, targets, enable, brake, LatchCommand(latch)))
                    self.applied_s.append(self._monotonic(t_us))
                    self.applied_us.append(t_us)
        self._outputs_changed(t_us)

    def _tick(self, t_us: int, gap_s: float) -> None:
        """One SysTick of main.c: the watchdog poll, and every 10 ms the control step and STATE."""
        mode, wd_state = self.board.poll(t_us)
        if t_us - self._last_control_us < CONTROL_PERIOD_US:
            self._after_poll(t_us, mode, wd_state, gap_s)
            return
        self._watchdog_event(t_us, wd_state, gap_s)
        self._last_control_us = t_us
        self._plant_to(t_us)
        self.board.tick(t_us, self._raw_counts())
        wire = self.board.state_frame(t_us, self._gyro_mrad_s(), self.gyro_ok, self._latch_sensed())
        self._send(wire, t_us)
        self._outputs_changed(t_us)     # new duties

    def _after_poll(self, t_us: int, mode: int, wd_state: int, gap_s: float) -> None:
        self._watchdog_event(t_us, wd_state, gap_s)
        if mode != self._outputs[0]:
            self._outputs_changed(t_us)     # the watchdog braked

    def _watchdog_event(self, t_us: int, wd_state: int, gap_s: float) -> None:
        if wd_state == WD_TIMEOUT and self._wd_state != WD_TIMEOUT:
            # When it fired (MCU time), and how long the simulation thread had slept (a busy machine).
            wd = self.board.watchdog()
            self._event('watchdog_timeout', WatchdogFire(((t_us - wd.last_command_us) & 0xFFFFFFFF) / 1e6, gap_s),
                        t_us)
        self._wd_state = wd_state

    def _send(self, wire: bytes, t_us: float) -> None:
        fate = frame_fate(self.seed, 'out', self._out_index, self.faults)
        self._out_index += 1
        if fate.drop:
            self.stats.frames_out_dropped += 1
            return
        if fate.corrupt:
            self.stats.frames_out_corrupted += 1
            wire = _corrupt(wire, fate.rng)
        if self.uart_pacing:
            queued = sum(len(b) for _, b in self._tx)
            if queued + len(wire) > UART_TX_QUEUE:
                return                  # board_uart_write: a frame that does not fit is dropped
            start = max(t_us, self._tx_line_free_us)
            for k, byte in enumerate(wire):
                self._tx.append((start + (k + 1) * UART_BYTE_US, bytes([byte])))
            self._tx_line_free_us = start + len(wire) * UART_BYTE_US
            self.stats.frames_out += 1
        else:
            self.stats.frames_out += 1
            self._write(wire, t_us)     # at once: a thread catching up answers early

    def _flush_tx(self, t_us: float) -> None:
        out = bytearray()
        while self._tx and self._tx[0][0] <= t_us:
            out += self._tx.popleft()[1]
        if out:
            self._write(bytes(out), t_us)

    def _garbage(self, t_us: int) -> None:
        if self.faults.garbage <= 0:
            return
        # Bursts at Poisson arrival times drawn from their own stream: the same seed gives the same
        # bursts at the same times after boot, however often the loop polls.
        rng = self._garbage_rng
        if self._next_garbage_us is None:
            self._next_garbage_us = rng.expovariate(self.faults.garbage) * 1e6
        while t_us >= self._next_garbage_us:
            self._next_garbage_us += rng.expovariate(self.faults.garbage) * 1e6
            self.stats.garbage_bursts += 1
            n = rng.randint(1, self.faults.garbage_max_bytes)
            self._write(bytes(rng.randrange(256) for _ in range(n)), t_us)

    def _write(self, data: bytes, t_us: float) -> None:
        """Write ``data``, sent at MCU time ``t_us``, to the pty (lost during an outage)."""
        if self._master is None or self._in_outage(t_us):
            return
        try:
            self.stats.bytes_out += os.write(self._master, data)
        except (BlockingIOError, InterruptedError, OSError):
            pass        # nobody reading (buffer full) or the port is gone: the bytes are lost


class BoardLoop:
    """The simulated boards of one world, in one thread: it reads their ptys and runs them on the
    world's clock (plant time = time.monotonic() - ``world.clock_offset_s``), stepping the world
    itself at every board's control step, in time order; a board's output change between two
    control steps (a received command, the watchdog) steps it to that moment. A wake-up simulates at
    most ``MAX_STEP_US`` (a stopped thread: the world's clock falls behind real time, every board's
    with it, rather than catching up in one go)."""

    def __init__(self, world: SimWorld, boards: list[SimulatedMcu]):
        self.world = world
        self.boards = list(boards)
        # The boards stand in for microcontrollers with a CPU of their own: on a loaded host their
        # thread is raised above the rest (it sleeps in select between passes) so that their periods
        # are kept. (At normal priority, in a 4-worker suite at load 43, the MCU reboot and driving
        # checks of test_serial_link_faults and test_driver failed: the boards ran late.)
        self._loop = LoopThread('simulated-mcus', self._pass, priority_boost=10)

    def start(self) -> 'BoardLoop':
        now = time.monotonic()
        with self.world.lock:
            self.world.clock_offset_s = now - self.world.time_s
            for b in self.boards:
                b._open_pty()
                b._started_s = now
                if b._clock_us == 0:
                    # Powered on together: one control phase for all, one world step per 10 ms.
                    b._offset_s = b.boot_s = b._last_wake_s = now
        self._loop.start()
        return self

    def stop(self) -> None:
        self._loop.stop()
        with self.world.lock:
            for b in self.boards:
                b._close_pty()

    def _pass(self) -> None:
        """One pass: the scheduled faults, the ports' bytes (waiting at most LOOP_WAIT_S for them),
        then every board and the world up to now."""
        now = time.monotonic()
        masters: dict[int, SimulatedMcu] = {}
        with self.world.lock:
            for b in self.boards:
                b._scheduled_faults(now)
                if b._vanished_until is not None and now >= b._vanished_until:
                    b._vanished_until = None
                    b._open_pty()
                    b._event('reappear')
                if b._vanished_until is None and b._master is not None:
                    masters[b._master] = b
        try:
            readable, _, _ = select.select(list(masters), [], [], LOOP_WAIT_S)
        except (OSError, ValueError):
            readable = []
        if not masters:
            time.sleep(LOOP_WAIT_S)
        now = time.monotonic()
        with self.world.lock:
            for fd in readable:
                b = masters[fd]
                if b._master == fd:
                    b._read(now)
            self.advance(now)

    def advance(self, now: float) -> None:
        """Run every board and the world up to ``now`` (time.monotonic())."""
        world = self.world
        target = now - world.clock_offset_s
        behind = target - world.time_s - MAX_STEP_US * 1e-6
        if behind > 0:
            world.clock_offset_s += behind
            for b in self.boards:
                b._offset_s += behind
            target -= behind
        gaps = [now - b._last_wake_s for b in self.boards]
        while True:
            due = [(b._world_s(b._next_step_us()), b) for b in self.boards]
            first = min(t for t, _ in due)
            if first > target:
                break
            # Everything before the earliest step, then the world to it, then that step.
            for (t, b), gap in zip(due, gaps):
                b._run_to((b._next_step_us() if t == first else b._us_at(first)) - 1, gap)
            world.step_to(first)
            for (t, b), gap in zip(due, gaps):
                if t == first:
                    b._run_to(b._next_step_us(), gap)
        for b, gap in zip(self.boards, gaps):
            b._run_to(b._us_at(target), gap)
            b._last_wake_s = now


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description='Run a simulated STM32 motor controller on a pty.')
    parser.add_argument('--link', help='create this symlink to the pty (a stable port path)')
    parser.add_argument('--faults', default='', help='fault spec, e.g. corrupt=0.01,drop=0.01,garbage=0.5')
    parser.add_argument('--profile', default='ideal_motor', help='plant noise profile (needs a motor lag)')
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
    # The handlers only record the signal: an Event.set() there would take the lock that the main
    # thread's Event.wait() may be holding when the signal lands (a hang).
    signals: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, _frame: signals.append(signum))
    signal.signal(signal.SIGINT, lambda signum, _frame: signals.append(signum))
    mcu.start()
    print(f'simulated MCU on {mcu.port}', flush=True)
    try:
        while not signals:
            time.sleep(0.1)
    finally:
        # Stopping already: more stop signals are moot. Ignored, not left to Python's handlers,
        # which the interpreter resets to the default at exit (a SIGINT then killed the process:
        # exit -2 in a fresh-clone suite).
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        mcu.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
