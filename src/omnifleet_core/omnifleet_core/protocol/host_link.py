"""The host side of the serial link, free of I/O and of ROS: what the bridge's serial driver does with bytes.

``HostLink`` turns received bytes into odometry and link state, and produces the bytes to send:
HELLO with retry until acknowledged (an acknowledgement of any HELLO of the current handshake counts:
they all carry the same configuration, and on a slow host the answer to one comes after the next was
sent), then COMMAND frames with the wheel targets. It never acts on a
bad frame (the stream decoder drops and counts them). Rules (docs/protocol.md, "Safety behaviour"):

* no valid STATE frame for ``stale_after_s`` (0.1 s) -> the link is STALE: commands become zero with
  the brake flag, and odometry holds (no extrapolation) until STATE frames return;
* odometry integrates the *cumulative* counts, so lost frames lose no motion; counts are differenced as
  32-bit integers and fed to ``WheelOdometry`` in pieces short enough for its 16-bit wrap rule;
* an MCU reboot (STATE without CONFIGURED after it was configured, or the MCU clock going backwards)
  re-baselines the counts (the pose is kept, no jump) and restarts the handshake;
* the transport calls ``on_open`` / ``on_close`` when the port (re)appears or vanishes.

Times are the host's monotonic clock [s]; MCU times are the STATE frames' microseconds.
"""
from __future__ import annotations

import enum
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Sequence

from omnifleet_core.geometry import Pose2D
from omnifleet_core.odometry import WheelOdometry
from omnifleet_core.protocol.frames import (SEQ_MODULUS, CommandFrame, FrameType, HelloAckFrame,
                                            HelloFrame, HelloResult, LatchCommand, StateFrame,
                                            StatusFlags, encode_frame, seq_distance)
from omnifleet_core.protocol.stream import StreamDecoder
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams

_ODOM_PIECE = 16000          # counts per WheelOdometry update, below its 32768 wrap limit


class LinkState(enum.Enum):
    DISCONNECTED = 'disconnected'   # no port open
    HANDSHAKE = 'handshake'         # port open, HELLO not acknowledged yet
    OK = 'ok'                       # configured and STATE frames arriving
    STALE = 'stale'                 # configured, but no valid STATE frame for stale_after_s


@dataclass(frozen=True)
class HostLinkConfig:
    """Link timing and the wheel controller parameters sent in HELLO."""

    params: RobotParams = DEFAULT_ROBOT
    stale_after_s: float = 0.1
    command_period_s: float = 0.02          # 50 Hz
    hello_retry_s: float = 0.1
    hello_fast_tries: int = 10
    hello_slow_retry_s: float = 1.0
    command_timeout_ms: int = 100
    kp: float = 2.0e-4                      # duty per count/s
    ki: float = 2.0e-3                      # duty per count
    kd: float = 0.0
    # The host's own command timeout: wheel targets not renewed for this long become zero [s]
    # (the bridge's cmd_timeout_s; inf = held until changed).
    targets_hold_s: float = math.inf

    def __post_init__(self) -> None:
        for name in ('stale_after_s', 'command_period_s', 'hello_retry_s', 'hello_slow_retry_s',
                     'targets_hold_s'):
            if not getattr(self, name) > 0:
                raise ValueError(f'HostLinkConfig.{name} must be > 0, got {getattr(self, name)}')
        if not 10 <= self.command_timeout_ms <= 1000:
            raise ValueError(f'HostLinkConfig.command_timeout_ms must be in 10..1000, got {self.command_timeout_ms}')

    @property
    def counts_per_rad(self) -> float:
        return self.params.counts_per_rev / (2.0 * math.pi)

    def hello(self, seq: int) -> HelloFrame:
        cpr = self.counts_per_rad
        return HelloFrame(seq, self.kp, self.ki, self.kd, 1.0 / (self.params.no_load_speed_rad_s * cpr),
                          self.params.max_wheel_speed_rad_s * cpr, self.command_timeout_ms)


@dataclass
class LinkStats:
    """Counters of one bridge run (all since start)."""

    bytes_in: int = 0
    bytes_out: int = 0
    frames_ok: int = 0
    frames_bad: int = 0
    bad_by_reason: Counter = field(default_factory=Counter)
    state_frames: int = 0
    # Gaps in the MCU's one sequence (it numbers HELLO_ACKs and STATEs alike): frames lost or
    # corrupted on the way.
    state_frames_missed: int = 0
    commands_sent: int = 0
    hellos_sent: int = 0
    hellos_acked: int = 0
    hellos_rejected: int = 0
    mcu_reboots: int = 0
    stale_events: int = 0
    port_opens: int = 0
    port_losses: int = 0
    mcu_bad_frames: int = 0          # as reported by the MCU (its count of bad frames from us)
    mcu_watchdog_faults: int = 0     # STATE frames that arrived with CMD_TIMEOUT newly set
    # STATE frames whose counts changed faster than the wheels can turn: not integrated (the counts
    # are re-baselined there, the pose kept)
    implausible_states: int = 0


@dataclass(frozen=True)
class OdometryUpdate:
    """What one valid STATE frame produced."""

    pose: Pose2D                                # odom frame
    twist: tuple[float, float, float]           # body frame, m/s and rad/s
    wheel_angles_rad: tuple[float, float, float]
    wheel_speeds_rad_s: tuple[float, float, float]
    gyro_z_rad_s: float
    state: StateFrame
    # When the MCU took this frame's readings, on the host's clock [s] (see McuClock).
    host_time_s: float = 0.0
    # MCU time since the previous valid STATE frame [s] (0 for the first after a (re)boot).
    dt_s: float = 0.0


class McuClock:
    """Maps the MCU's microsecond clock to the host clock: host = mcu + offset, with the offset the
    smallest (arrival - mcu) of the last ``window`` frames, so transport delays do not enter it and a
    slow drift between the two crystals is followed. The u32 MCU clock is unwrapped."""

    def __init__(self, window: int = 100):
        self.window = window
        self.reset()

    def reset(self) -> None:
        self._last_us: int | None = None
        self._mcu_s = 0.0
        self._offsets: list[float] = []

    def update(self, mcu_time_us: int, arrival_s: float) -> float:
        if self._last_us is not None:
            self._mcu_s += _int32_delta(mcu_time_us, self._last_us) * 1e-6
        else:
            self._mcu_s = mcu_time_us * 1e-6
        self._last_us = mcu_time_us
        self._offsets.append(arrival_s - self._mcu_s)
        if len(self._offsets) > self.window:
            self._offsets.pop(0)
        return self._mcu_s + min(self._offsets)


def wheel_targets_counts_s(wheel_speeds_rad_s: Sequence[float],
                           config: HostLinkConfig = HostLinkConfig()) -> tuple[int, int, int]:
    """COMMAND targets [counts/s] for wheel speeds [rad/s], saturated at the wheel-speed limit by one
    common factor (direction of motion kept)."""
    w = [float(v) for v in wheel_speeds_rad_s]
    if len(w) != 3 or not all(math.isfinite(v) for v in w):
        raise ValueError(f'wheel speeds must be 3 finite numbers, got {wheel_speeds_rad_s!r}')
    limit = config.params.max_wheel_speed_rad_s
    peak = max(abs(v) for v in w)
    scale = limit / peak if peak > limit else 1.0
    cpr = config.counts_per_rad
    return tuple(int(round(v * scale * cpr)) for v in w)


def _int32_delta(current: int, previous: int) -> int:
    return (current - previous + 2**31) % 2**32 - 2**31


class HostLink:
    """The serial bridge's protocol logic. Feed it bytes and time; write what it returns."""

    def __init__(self, config: HostLinkConfig = HostLinkConfig(), initial_pose: Pose2D = Pose2D()):
        self.config = config
        self.odometry = WheelOdometry(config.params, initial_pose)
        self.stats = LinkStats()
        self.state = LinkState.DISCONNECTED
        self.decoder = StreamDecoder(accept=[FrameType.STATE, FrameType.HELLO_ACK])
        self.tx_seq = 0
        self.mcu_configured_seen = False
        self.firmware_version: int | None = None
        self.device_id: int | None = None
        self.last_state: StateFrame | None = None
        self._rx_seq: int | None = None      # seq of the last frame from the MCU, of any type
        self.last_state_host_s: float | None = None
        self._hello_seqs: set[int] = set()      # the HELLOs sent in the current handshake
        self._hello_sent_s = -math.inf
        self._hello_tries = 0
        self._last_command_s = -math.inf
        self._targets = (0, 0, 0)
        self._targets_s = -math.inf         # when the targets were set
        self._latch = LatchCommand.HOLD
        self._odom_counts: list[float] | None = None     # unwrapped counts fed to WheelOdometry
        self._wheel_angle = [0.0, 0.0, 0.0]
        self._wheel_speed = (0.0, 0.0, 0.0)
        self.clock = McuClock()

    # Transport events --------------------------------------------------------------------------
    def on_open(self, now_s: float) -> bytes:
        """The port opened: forget partial input, start the handshake. Returns the first HELLO."""
        self.stats.port_opens += 1
        self.decoder.discard_partial()
        self.state = LinkState.HANDSHAKE
        self._hello_seqs.clear()
        self._hello_tries = 0
        self.last_state_host_s = now_s      # staleness counts from the open
        return self._send_hello(now_s)

    def on_close(self, now_s: float) -> None:
        """The port vanished (or was closed)."""
        if self.state is not LinkState.DISCONNECTED:
            self.stats.port_losses += 1
        self.state = LinkState.DISCONNECTED

    @property
    def configured(self) -> bool:
        return self.state in (LinkState.OK, LinkState.STALE)

    @property
    def pose(self) -> Pose2D:
        return self.odometry.pose

    # Input -------------------------------------------------------------------------------------
    def on_bytes(self, data: bytes, now_s: float) -> list[OdometryUpdate]:
        """Bytes read from the port; returns one update per valid STATE frame."""
        self.stats.bytes_in += len(data)
        updates = []
        for frame in self.decoder.feed(data):
            if isinstance(frame, (HelloAckFrame, StateFrame)):
                self._count_gap(frame.seq)
            if isinstance(frame, HelloAckFrame):
                self._on_ack(frame)
            elif isinstance(frame, StateFrame):
                update = self._on_state(frame, now_s)
                if update is not None:
                    updates.append(update)
        c = self.decoder.counters
        self.stats.frames_ok, self.stats.frames_bad = c.frames_ok, c.frames_bad
        self.stats.bad_by_reason = c.bad_by_reason
        return updates

    def _count_gap(self, seq: int) -> None:
        """Count the frames missing between the last MCU frame and this one (a jump back is a
        reboot, not a loss)."""
        if self._rx_seq is not None:
            gap = seq_distance(seq, self._rx_seq)
            if 1 < gap < SEQ_MODULUS // 2:
                self.stats.state_frames_missed += gap - 1
        self._rx_seq = seq

    def _on_ack(self, ack: HelloAckFrame) -> None:
        if ack.acked_seq not in self._hello_seqs or self.state is not LinkState.HANDSHAKE:
            return
        self.firmware_version, self.device_id = ack.firmware_version, ack.device_id
        if ack.result is HelloResult.OK:
            self.stats.hellos_acked += 1
            self.state = LinkState.OK
            self._hello_seqs.clear()
        else:
            self.stats.hellos_rejected += 1   # keep retrying; the diagnostics show it

    def _on_state(self, s: StateFrame, now_s: float) -> OdometryUpdate | None:
        self.stats.state_frames += 1
        prev = self.last_state
        rebooted = False
        if prev is not None:
            went_back = _int32_delta(s.mcu_time_us, prev.mcu_time_us) < 0
            lost_config = self.mcu_configured_seen and not (s.status & StatusFlags.CONFIGURED)
            rebooted = went_back or lost_config
            if (s.status & StatusFlags.CMD_TIMEOUT) and not (prev.status & StatusFlags.CMD_TIMEOUT):
                self.stats.mcu_watchdog_faults += 1
        self.stats.mcu_bad_frames = s.bad_frames
        if rebooted:
            self.stats.mcu_reboots += 1
            self.mcu_configured_seen = False
            self._odom_counts = None            # re-baseline on these counts: the pose stays
            self.clock.reset()
            if self.state is not LinkState.DISCONNECTED:
                self.state = LinkState.HANDSHAKE
                self._hello_seqs.clear()
                self._hello_tries = 0
                self._hello_sent_s = -math.inf  # HELLO at the next poll
        if s.status & StatusFlags.CONFIGURED and self.state in (LinkState.OK, LinkState.STALE):
            self.mcu_configured_seen = True
        if self.state is LinkState.STALE:
            self.state = LinkState.OK
        dt_s = _int32_delta(s.mcu_time_us, prev.mcu_time_us) * 1e-6 if (prev and not rebooted) else 0.0
        self.last_state = s
        self.last_state_host_s = now_s
        self._integrate(s.counts, dt_s)
        return OdometryUpdate(self.odometry.pose, self.odometry.twist, tuple(self._wheel_angle),
                              self._wheel_speed, s.gyro_z_rad_s, s, self.clock.update(s.mcu_time_us, now_s),
                              max(dt_s, 0.0))

    def _integrate(self, counts: Sequence[int], dt_s: float) -> None:
        rad_per_count = 1.0 / self.config.counts_per_rad
        if self._odom_counts is None:
            # Baseline: WheelOdometry restarts from these counts, keeping its pose.
            self._odom_counts = [float(c) for c in counts]
            self.odometry.reset(self.odometry.pose, self._odom_counts)
            self._raw_counts = list(counts)
            self._wheel_speed = (0.0, 0.0, 0.0)
            return
        deltas = [_int32_delta(c, p) for c, p in zip(counts, self._raw_counts)]
        self._raw_counts = list(counts)
        limit = self.max_count_delta(dt_s)
        if max(abs(d) for d in deltas) > limit:
            # Faster than the wheels can turn (a CRC-valid frame with corrupted counts, or an MCU
            # counter glitch): not motion. Re-baseline on these counts; the pose stays.
            self.stats.implausible_states += 1
            self._odom_counts = [float(c) for c in counts]
            self.odometry.reset(self.odometry.pose, self._odom_counts)
            self._wheel_speed = (0.0, 0.0, 0.0)
            return
        pieces = max(1, math.ceil(max(abs(d) for d in deltas) / _ODOM_PIECE))
        twist_sum = [0.0, 0.0, 0.0]
        for k in range(pieces):
            step = [d / pieces for d in deltas]
            self._odom_counts = [c + s for c, s in zip(self._odom_counts, step)]
            self.odometry.update(self._odom_counts, dt_s / pieces if dt_s > 0 else None)
            twist_sum = [a + b for a, b in zip(twist_sum, self.odometry.twist)]
        if dt_s > 0:
            self.odometry.twist = tuple(t / pieces for t in twist_sum)
            self._wheel_speed = tuple(d * rad_per_count / dt_s for d in deltas)
        for i, d in enumerate(deltas):
            self._wheel_angle[i] += d * rad_per_count

    def max_count_delta(self, dt_s: float) -> float:
        """The largest count change a wheel can make in ``dt_s`` of MCU time: four times its
        no-load speed (a wheel driven from outside, e.g. the robot pushed, with margin), plus 100
        counts of slack; a frame's dt is the MCU's own clock, so a long gap allows the motion it
        covers."""
        speed = 4.0 * self.config.params.no_load_speed_rad_s * self.config.counts_per_rad
        return speed * max(dt_s, self.config.command_period_s) + 100.0

    # Output ------------------------------------------------------------------------------------
    def set_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float], now_s: float,
                         latch: LatchCommand = LatchCommand.HOLD) -> bytes:
        """New wheel targets [rad/s]: returns a COMMAND frame to send right away (empty if not
        configured). The targets are saturated at the robot's wheel-speed limit by one common factor."""
        self._targets = wheel_targets_counts_s(wheel_speeds_rad_s, self.config)
        self._targets_s = now_s
        if latch is not LatchCommand.HOLD:
            self._latch = latch     # kept until the opposite command
        return self._send_command(now_s) if self.configured else b''

    def set_latch(self, latch: LatchCommand, now_s: float) -> bytes:
        """Command the docking latch (ENGAGE or RELEASE; repeated in every COMMAND until changed).
        Returns a COMMAND frame to send right away (empty if not configured)."""
        if latch is not LatchCommand.HOLD:
            self._latch = latch
        return self._send_command(now_s) if self.configured else b''

    def poll(self, now_s: float) -> bytes:
        """Call often (50 Hz or more): staleness, HELLO retries, the targets' hold time, the periodic
        COMMAND."""
        out = b''
        if now_s - self._targets_s > self.config.targets_hold_s and self._targets != (0, 0, 0):
            self._targets = (0, 0, 0)       # not renewed (the commander is gone): zero, sent now
            self._last_command_s = -math.inf
        if self.state is LinkState.DISCONNECTED:
            return out
        if (self.state is LinkState.OK and self.last_state_host_s is not None
                and now_s - self.last_state_host_s > self.config.stale_after_s):
            self.state = LinkState.STALE
            self.stats.stale_events += 1
        if self.state is LinkState.HANDSHAKE:
            retry = (self.config.hello_retry_s if self._hello_tries < self.config.hello_fast_tries
                     else self.config.hello_slow_retry_s)
            if now_s - self._hello_sent_s >= retry:
                out += self._send_hello(now_s)
        elif now_s - self._last_command_s >= self.config.command_period_s * 0.9:
            out += self._send_command(now_s)
        return out

    def _next_seq(self) -> int:
        seq = self.tx_seq
        self.tx_seq = (self.tx_seq + 1) % SEQ_MODULUS
        return seq

    def _send_hello(self, now_s: float) -> bytes:
        seq = self._next_seq()
        self._hello_seqs.add(seq)
        self._hello_sent_s = now_s
        self._hello_tries += 1
        self.stats.hellos_sent += 1
        wire = encode_frame(self.config.hello(seq))
        self.stats.bytes_out += len(wire)
        return wire

    def _send_command(self, now_s: float) -> bytes:
        stale = self.state is not LinkState.OK
        targets = (0, 0, 0) if stale else self._targets
        # The latch command is repeated in every frame (idempotent on the MCU), so a lost frame
        # cannot lose an engage or release.
        frame = CommandFrame(self._next_seq(), targets, enable=True, brake=stale, latch=self._latch)
        self._last_command_s = now_s
        self.stats.commands_sent += 1
        wire = encode_frame(frame)
        self.stats.bytes_out += len(wire)
        return wire

    @property
    def commanded_targets_counts_s(self) -> tuple[int, int, int]:
        """The targets the next COMMAND carries (zero while the link is not OK)."""
        return (0, 0, 0) if self.state is not LinkState.OK else self._targets
