"""The shared test vectors: frames byte for byte, checked by the Python tests and the C host tests.

``python -m omnifleet_core.protocol.vectors`` prints the file; ``--write`` rewrites
``firmware/test/vectors.txt``. Line formats (one token per field, hex without spaces, wire bytes
include the trailing 0x00 delimiter):

    FRAME <name> <TYPE> <seq> <fields in payload order...> = <wire hex>
    BAD <name> <reason> = <wire hex>               (the decoder must reject it for that reason)
    STREAM <name> <frames_ok> <frames_bad> = <hex>  (a byte stream with garbage)

Field order: HELLO kp ki kd feedforward max_speed_counts_s command_timeout_ms flags;
HELLO_ACK acked_seq firmware_version device_id result; COMMAND t1 t2 t3 enable brake latch;
STATE mcu_time_us c1 c2 c3 d1 d2 d3 gyro_z_mrad_s last_command_seq status bad_frames latch.
Floats are exactly representable in binary32, so C's strtof reads the same bits.
"""
from __future__ import annotations

import argparse
import struct
import sys
from pathlib import Path

from omnifleet_core.protocol.cobs import cobs_encode
from omnifleet_core.protocol.crc import crc16_ccitt_false
from omnifleet_core.protocol.frames import (CommandFrame, Frame, HelloAckFrame, HelloFrame, HelloResult,
                                            LatchCommand, StateFrame, encode_frame, pack_frame)

VECTORS_FILE = Path(__file__).resolve().parents[4] / 'firmware' / 'test' / 'vectors.txt'

FRAMES: list[tuple[str, Frame]] = [
    ('hello_typical', HelloFrame(0, 0.0009765625, 0.015625, 0.0, 0.0001220703125, 6144.0, 100, 0)),
    ('hello_ack_ok', HelloAckFrame(1, 0, 0x0100, 0x1234ABCD, HelloResult.OK)),
    ('hello_ack_rejected', HelloAckFrame(0xFFFF, 0xFFFE, 0x0100, 0, HelloResult.REJECTED)),
    ('command_zero_disabled', CommandFrame(0, (0, 0, 0), enable=False)),
    ('command_drive', CommandFrame(7, (1200, -600, -600), enable=True)),
    ('command_brake_latch_engage', CommandFrame(0x1FF, (0, 0, 0), enable=True, brake=True,
                                                latch=LatchCommand.ENGAGE)),
    ('command_extremes_release', CommandFrame(0xFFFF, (32767, -32768, -1), enable=True,
                                              latch=LatchCommand.RELEASE)),
    ('state_boot', StateFrame(0, 0, (0, 0, 0))),
    ('state_running', StateFrame(12345, 987654321, (3960, -7920, 42), (2500, -10000, 0), -1571, 7,
                                 0x0003, 2, 0x01)),
    ('state_extremes', StateFrame(0xFFFF, 0xFFFFFFFF, (2147483647, -2147483648, -1), (10000, -10000, 1),
                                  32767, 0xFFFF, 0x007F, 0xFFFF, 0x03)),
]


def _wire(raw: bytes) -> bytes:
    return cobs_encode(raw) + b'\x00'


def _with_crc(body: bytes) -> bytes:
    return body + struct.pack('<H', crc16_ccitt_false(body))


def _bad_vectors() -> list[tuple[str, str, bytes]]:
    good = pack_frame(CommandFrame(7, (1200, -600, -600)))
    flipped = bytearray(good)
    flipped[5] ^= 0x10
    return [
        ('crc_bit_flip', 'crc', _wire(bytes(flipped))),
        ('crc_swapped', 'crc', _wire(good[:-2] + good[-1:] + good[-2:-1])),
        ('version_2', 'version', _wire(_with_crc(b'\x02' + good[1:-2]))),
        ('unknown_type', 'type', _wire(_with_crc(b'\x01\x7f' + good[2:-2]))),
        ('command_payload_short', 'length', _wire(_with_crc(good[:-3]))),
        ('state_payload_long', 'length',
         _wire(_with_crc(pack_frame(StateFrame(1, 2, (3, 4, 5)))[:-2] + b'\x00'))),
        ('too_short', 'short', _wire(b'\x01\x02\x03')),
        ('cobs_overrun', 'cobs', b'\x05\x01\x02\x00'),
        ('command_undefined_flags', 'field', _wire(_with_crc(good[:-4] + b'\x0d\x00'))),
        ('hello_ack_undefined_result', 'field',
         _wire(_with_crc(pack_frame(HelloAckFrame(1, 0, 1, 2))[:-4] + b'\x07\x00'))),
    ]


def _stream_vectors() -> list[tuple[str, int, int, bytes]]:
    a = encode_frame(StateFrame(1, 10000, (1, 2, 3)))
    b = encode_frame(CommandFrame(2, (100, 200, 300)))
    corrupt = bytearray(encode_frame(StateFrame(3, 20000, (4, 5, 6))))
    corrupt[10] ^= 0xFF
    if corrupt[10] == 0:
        corrupt[10] = 0x55
    c = encode_frame(HelloAckFrame(4, 0, 0x0100, 99))
    garbage_long = bytes((i % 251) + 1 for i in range(80))   # no zero: one overflow
    # The two leading garbage bytes spoil frame a (same block): bad = a, corrupt, overflow.
    stream = (b'\x13\x37' + a + bytes(corrupt) + b + b'\x00\x00' + garbage_long + b'\x00' + c
              + b'\xaa\xbb')
    return [
        ('clean_pair', 2, 0, a + b),
        ('garbage_corrupt_overflow', 2, 3, stream),
        ('leading_delimiters', 1, 0, b'\x00\x00\x00' + a),
        ('split_tail_incomplete', 1, 0, a + b[:-1]),
    ]


def _fields(frame: Frame) -> list[str]:
    if isinstance(frame, HelloFrame):
        vals = [frame.kp, frame.ki, frame.kd, frame.feedforward, frame.max_speed_counts_s]
        return [repr(float(v)) for v in vals] + [str(frame.command_timeout_ms), str(frame.flags)]
    if isinstance(frame, HelloAckFrame):
        return [str(frame.acked_seq), str(frame.firmware_version), str(frame.device_id), str(int(frame.result))]
    if isinstance(frame, CommandFrame):
        return [*map(str, frame.targets_counts_s), str(int(frame.enable)), str(int(frame.brake)),
                str(int(frame.latch))]
    return [str(frame.mcu_time_us), *map(str, frame.counts), *map(str, frame.duties),
            str(frame.gyro_z_mrad_s), str(frame.last_command_seq), str(frame.status),
            str(frame.bad_frames), str(frame.latch)]


def render_vectors() -> str:
    lines = ['# omnifleet serial protocol test vectors: generated by',
             '#   python -m omnifleet_core.protocol.vectors --write',
             '# Checked byte for byte by src/omnifleet_core/test/test_protocol.py and firmware/test.',
             '# Formats: see omnifleet_core/protocol/vectors.py.']
    for name, frame in FRAMES:
        lines.append(' '.join(['FRAME', name, frame.TYPE.name, str(frame.seq), *_fields(frame), '=',
                               encode_frame(frame).hex()]))
    for name, reason, wire in _bad_vectors():
        lines.append(f'BAD {name} {reason} = {wire.hex()}')
    for name, ok, bad, data in _stream_vectors():
        lines.append(f'STREAM {name} {ok} {bad} = {data.hex()}')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--write', action='store_true', help=f'rewrite {VECTORS_FILE}')
    args = parser.parse_args(argv)
    text = render_vectors()
    if args.write:
        VECTORS_FILE.parent.mkdir(parents=True, exist_ok=True)
        VECTORS_FILE.write_text(text, encoding='utf-8')
        print(f'wrote {VECTORS_FILE}')
    else:
        sys.stdout.write(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
