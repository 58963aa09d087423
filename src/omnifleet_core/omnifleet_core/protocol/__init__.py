"""The host <-> STM32 serial protocol (docs/protocol.md): COBS framing, CRC-16, frames, stream decoder."""
from omnifleet_core.protocol.cobs import CobsError, cobs_decode, cobs_encode
from omnifleet_core.protocol.crc import crc16_ccitt_false
from omnifleet_core.protocol.frames import (DUTY_SCALE, GYRO_SCALE, MAX_ENCODED_FRAME, PROTOCOL_VERSION,
                                            BadFrameReason, CommandFrame, Frame, FrameError, FrameType,
                                            HelloAckFrame, HelloFrame, HelloResult, LatchCommand,
                                            LatchState, StateFrame, StatusFlags, decode_block,
                                            encode_frame, pack_frame, parse_frame, seq_distance,
                                            seq_newer)
from omnifleet_core.protocol.stream import LinkCounters, StreamDecoder

__all__ = [
    'CobsError', 'cobs_decode', 'cobs_encode', 'crc16_ccitt_false', 'DUTY_SCALE', 'GYRO_SCALE',
    'MAX_ENCODED_FRAME', 'PROTOCOL_VERSION', 'BadFrameReason', 'CommandFrame', 'Frame', 'FrameError',
    'FrameType', 'HelloAckFrame', 'HelloFrame', 'HelloResult', 'LatchCommand', 'LatchState',
    'StateFrame', 'StatusFlags', 'decode_block', 'encode_frame', 'pack_frame', 'parse_frame',
    'seq_distance', 'seq_newer', 'LinkCounters', 'StreamDecoder',
]
