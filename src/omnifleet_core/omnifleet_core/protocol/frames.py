"""The omnifleet serial protocol's frames (docs/protocol.md): layout, packing and parsing.

A frame on the wire is ``COBS(version | type | seq | payload | crc) 0x00``: version and type are u8,
seq is u16, the CRC is CRC-16/CCITT-FALSE over everything before it. Every multi-byte field is
little-endian. Each sender numbers all of its frames with one u16 sequence counter that wraps.
"""
from __future__ import annotations

import enum
import struct
from dataclasses import dataclass
from typing import Union

from omnifleet_core.protocol.cobs import CobsError, cobs_decode, cobs_encode
from omnifleet_core.protocol.crc import crc16_ccitt_false

PROTOCOL_VERSION = 1
DELIMITER = b'\x00'
HEADER = struct.Struct('<BBH')
CRC = struct.Struct('<H')
SEQ_MODULUS = 1 << 16
# Duties travel as int16 in units of 1/DUTY_SCALE (10000 = full PWM forward).
DUTY_SCALE = 10000
# Gyro rate travels as int16 milliradians per second.
GYRO_SCALE = 1000.0


class FrameType(enum.IntEnum):
    """The frame types. Host to MCU below 0x80, MCU to host at 0x80 and above."""

    HELLO = 0x01
    COMMAND = 0x02
    HELLO_ACK = 0x81
    STATE = 0x82


class LatchCommand(enum.IntEnum):
    """What the host asks of the docking latch actuator (command flags bits 2-3)."""

    HOLD = 0        # keep the actuator as it is
    ENGAGE = 1
    RELEASE = 2


class CommandFlags(enum.IntFlag):
    ENABLE = 0x01   # drive the motors; clear: PWM off (coast)
    BRAKE = 0x02    # short the motor terminals (L298N fast stop); wins over ENABLE


class StatusFlags(enum.IntFlag):
    """MCU status and fault bits of the state frame."""

    ENABLED = 0x0001        # the motors are being driven by the wheel PID
    CONFIGURED = 0x0002     # a HELLO was accepted since boot; clear right after any reset
    CMD_TIMEOUT = 0x0004    # latched command-watchdog fault: no valid command for the timeout
    BRAKING = 0x0008        # the bridges short the motors
    GYRO_FAULT = 0x0010     # the gyro did not answer on I2C; gyro_z is 0
    RESET_IWDG = 0x0020     # the last reset came from the independent watchdog
    PARAM_REJECTED = 0x0040  # the last HELLO's parameters were out of range (defaults kept)


class LatchState(enum.IntFlag):
    ENGAGED = 0x01          # the latch sensor reports engaged
    ACTUATOR_ON = 0x02      # the actuator output is driven to engage


class HelloResult(enum.IntEnum):
    OK = 0
    REJECTED = 1


class FrameError(ValueError):
    """A block that is not a valid frame; ``reason`` says which check failed."""

    def __init__(self, reason: 'BadFrameReason', detail: str):
        super().__init__(f'{reason.value}: {detail}')
        self.reason = reason


class BadFrameReason(enum.Enum):
    COBS = 'cobs'
    SHORT = 'short'
    CRC = 'crc'
    VERSION = 'version'
    TYPE = 'type'
    LENGTH = 'length'
    FIELD = 'field'
    OVERFLOW = 'overflow'


@dataclass(frozen=True)
class HelloFrame:
    """Host to MCU at start (and after an MCU reboot): the wheel controller's parameters.

    Gains act on the wheel-speed error in counts/s and produce a duty in [-1, 1]:
    kp [1/(count/s)], ki [1/count], kd [s/count], feedforward [1/(count/s)].
    """

    seq: int
    kp: float
    ki: float
    kd: float
    feedforward: float
    max_speed_counts_s: float
    command_timeout_ms: int = 100
    flags: int = 0

    TYPE = FrameType.HELLO
    PAYLOAD = struct.Struct('<fffffHH')

    def payload(self) -> bytes:
        return self.PAYLOAD.pack(self.kp, self.ki, self.kd, self.feedforward, self.max_speed_counts_s,
                                 self.command_timeout_ms, self.flags)

    @classmethod
    def from_payload(cls, seq: int, data: bytes) -> 'HelloFrame':
        return cls(seq, *cls.PAYLOAD.unpack(data))


@dataclass(frozen=True)
class HelloAckFrame:
    """MCU to host: the answer to the HELLO whose sequence is ``acked_seq``."""

    seq: int
    acked_seq: int
    firmware_version: int
    device_id: int
    result: HelloResult = HelloResult.OK

    TYPE = FrameType.HELLO_ACK
    PAYLOAD = struct.Struct('<HHIBx')

    def payload(self) -> bytes:
        return self.PAYLOAD.pack(self.acked_seq, self.firmware_version, self.device_id, int(self.result))

    @classmethod
    def from_payload(cls, seq: int, data: bytes) -> 'HelloAckFrame':
        acked, fw, dev, result = cls.PAYLOAD.unpack(data)
        try:
            result = HelloResult(result)
        except ValueError as exc:
            raise FrameError(BadFrameReason.FIELD, f'HELLO_ACK result {result} unknown') from exc
        return cls(seq, acked, fw, dev, result)


@dataclass(frozen=True)
class CommandFrame:
    """Host to MCU at 50 Hz: the three wheel-speed targets [counts/s] and the drive flags."""

    seq: int
    targets_counts_s: tuple[int, int, int]
    enable: bool = True
    brake: bool = False
    latch: LatchCommand = LatchCommand.HOLD

    TYPE = FrameType.COMMAND
    PAYLOAD = struct.Struct('<hhhBx')

    def payload(self) -> bytes:
        flags = (CommandFlags.ENABLE if self.enable else 0) | (CommandFlags.BRAKE if self.brake else 0)
        flags |= int(self.latch) << 2
        return self.PAYLOAD.pack(*self.targets_counts_s, int(flags))

    @classmethod
    def from_payload(cls, seq: int, data: bytes) -> 'CommandFrame':
        t1, t2, t3, flags = cls.PAYLOAD.unpack(data)
        latch_bits = (flags >> 2) & 0x03
        if latch_bits == 3 or flags & 0xF0:
            raise FrameError(BadFrameReason.FIELD, f'COMMAND flags 0x{flags:02x} have undefined bits')
        return cls(seq, (t1, t2, t3), bool(flags & CommandFlags.ENABLE), bool(flags & CommandFlags.BRAKE),
                   LatchCommand(latch_bits))


@dataclass(frozen=True)
class StateFrame:
    """MCU to host at 100 Hz. Counts are cumulative since MCU boot (int32, wrapping)."""

    seq: int
    mcu_time_us: int
    counts: tuple[int, int, int]
    duties: tuple[int, int, int] = (0, 0, 0)        # 1/DUTY_SCALE
    gyro_z_mrad_s: int = 0
    last_command_seq: int = 0
    status: int = 0
    bad_frames: int = 0
    latch: int = 0

    TYPE = FrameType.STATE
    PAYLOAD = struct.Struct('<IiiihhhhHHHBx')

    def payload(self) -> bytes:
        return self.PAYLOAD.pack(self.mcu_time_us, *self.counts, *self.duties, self.gyro_z_mrad_s,
                                 self.last_command_seq, self.status, self.bad_frames, self.latch)

    @classmethod
    def from_payload(cls, seq: int, data: bytes) -> 'StateFrame':
        v = cls.PAYLOAD.unpack(data)
        return cls(seq, v[0], (v[1], v[2], v[3]), (v[4], v[5], v[6]), v[7], v[8], v[9], v[10], v[11])

    @property
    def status_flags(self) -> StatusFlags:
        return StatusFlags(self.status & sum(StatusFlags))

    @property
    def gyro_z_rad_s(self) -> float:
        return self.gyro_z_mrad_s / GYRO_SCALE


Frame = Union[HelloFrame, HelloAckFrame, CommandFrame, StateFrame]
FRAME_CLASSES: dict[FrameType, type] = {c.TYPE: c for c in (HelloFrame, HelloAckFrame, CommandFrame, StateFrame)}
MAX_RAW_FRAME = HEADER.size + max(c.PAYLOAD.size for c in FRAME_CLASSES.values()) + CRC.size
# COBS adds one byte per 254 plus one; the delimiter is not counted.
MAX_ENCODED_FRAME = MAX_RAW_FRAME + MAX_RAW_FRAME // 254 + 1


def pack_frame(frame: Frame) -> bytes:
    """The raw frame (header, payload, CRC) before COBS."""
    if not 0 <= frame.seq < SEQ_MODULUS:
        raise ValueError(f'{type(frame).__name__}.seq must be in [0, 65535], got {frame.seq}')
    body = HEADER.pack(PROTOCOL_VERSION, int(frame.TYPE), frame.seq) + frame.payload()
    return body + CRC.pack(crc16_ccitt_false(body))


def encode_frame(frame: Frame) -> bytes:
    """The bytes to write on the wire: COBS-encoded frame followed by the 0x00 delimiter."""
    return cobs_encode(pack_frame(frame)) + DELIMITER


def parse_frame(raw: bytes) -> Frame:
    """Parse a raw (already COBS-decoded) frame; raises FrameError naming the failed check."""
    if len(raw) < HEADER.size + CRC.size:
        raise FrameError(BadFrameReason.SHORT, f'{len(raw)} bytes, need at least {HEADER.size + CRC.size}')
    body, (crc,) = raw[:-CRC.size], CRC.unpack(raw[-CRC.size:])
    expected = crc16_ccitt_false(body)
    if crc != expected:
        raise FrameError(BadFrameReason.CRC, f'CRC 0x{crc:04x}, computed 0x{expected:04x}')
    version, type_code, seq = HEADER.unpack(body[:HEADER.size])
    if version != PROTOCOL_VERSION:
        raise FrameError(BadFrameReason.VERSION, f'protocol version {version}, expected {PROTOCOL_VERSION}')
    try:
        frame_type = FrameType(type_code)
    except ValueError as exc:
        raise FrameError(BadFrameReason.TYPE, f'unknown frame type 0x{type_code:02x}') from exc
    cls = FRAME_CLASSES[frame_type]
    payload = body[HEADER.size:]
    if len(payload) != cls.PAYLOAD.size:
        raise FrameError(BadFrameReason.LENGTH, f'{frame_type.name} payload is {len(payload)} bytes, '
                                                f'expected {cls.PAYLOAD.size}')
    return cls.from_payload(seq, payload)


def decode_block(block: bytes) -> Frame:
    """Decode one COBS block (the bytes between two delimiters) into a frame."""
    try:
        raw = cobs_decode(block)
    except CobsError as exc:
        raise FrameError(BadFrameReason.COBS, str(exc)) from exc
    return parse_frame(raw)


def seq_newer(candidate: int, reference: int) -> bool:
    """True if sequence ``candidate`` comes after ``reference`` (u16 serial-number arithmetic)."""
    diff = (candidate - reference) % SEQ_MODULUS
    return 0 < diff < SEQ_MODULUS // 2


def seq_distance(later: int, earlier: int) -> int:
    """How many steps ``later`` is past ``earlier`` (mod 2^16)."""
    return (later - earlier) % SEQ_MODULUS
