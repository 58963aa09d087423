"""The serial protocol codec: COBS, CRC, frames, stream decoder, and the shared vectors file."""
from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifleet_core.protocol import (MAX_ENCODED_FRAME, BadFrameReason, CobsError, CommandFrame,
                                     FrameError, FrameType, HelloAckFrame, HelloFrame, LatchCommand,
                                     StateFrame, StreamDecoder, cobs_decode, cobs_encode,
                                     crc16_ccitt_false, decode_block, encode_frame, seq_newer)
from omnifleet_core.protocol.vectors import FRAMES, VECTORS_FILE, render_vectors


def test_crc_check_value():
    assert crc16_ccitt_false(b'123456789') == 0x29B1
    assert crc16_ccitt_false(b'') == 0xFFFF


@given(st.binary(max_size=600))
def test_cobs_roundtrip_has_no_zero(data):
    enc = cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(enc) == data


def test_cobs_known_encodings():
    # The examples of the COBS paper and its common references.
    assert cobs_encode(b'\x00') == b'\x01\x01'
    assert cobs_encode(b'\x00\x00') == b'\x01\x01\x01'
    assert cobs_encode(b'\x11\x22\x00\x33') == b'\x03\x11\x22\x02\x33'
    assert cobs_encode(bytes(range(1, 255))) == b'\xff' + bytes(range(1, 255)) + b'\x01'
    with pytest.raises(CobsError):
        cobs_decode(b'\x05\x01\x02')


frames_st = st.one_of(
    st.builds(CommandFrame, st.integers(0, 65535), st.tuples(*[st.integers(-32768, 32767)] * 3),
              st.booleans(), st.booleans(), st.sampled_from(list(LatchCommand))),
    st.builds(StateFrame, st.integers(0, 65535), st.integers(0, 2**32 - 1),
              st.tuples(*[st.integers(-2**31, 2**31 - 1)] * 3), st.tuples(*[st.integers(-10000, 10000)] * 3),
              st.integers(-32768, 32767), st.integers(0, 65535), st.integers(0, 127),
              st.integers(0, 65535), st.integers(0, 3)),
)


@given(frames_st)
def test_frame_roundtrip(frame):
    wire = encode_frame(frame)
    assert wire.endswith(b'\x00') and 0 not in wire[:-1]
    assert len(wire) - 1 <= MAX_ENCODED_FRAME
    assert decode_block(wire[:-1]) == frame


@settings(max_examples=300)
@given(frames_st, st.integers(0, 200), st.integers(1, 255))
def test_any_single_byte_corruption_is_rejected(frame, pos, xor):
    """A corrupted byte (even one that becomes a delimiter) never yields a frame."""
    wire = bytearray(encode_frame(frame))
    pos %= len(wire) - 1
    wire[pos] ^= xor
    dec = StreamDecoder()
    assert dec.feed(bytes(wire)) == []
    assert dec.counters.frames_bad >= 1


def test_stream_resyncs_after_garbage():
    rng = random.Random(4)
    frames = [StateFrame(i, i * 10000, (i, -i, 2 * i)) for i in range(200)]
    data = bytearray()
    for f in frames:
        if rng.random() < 0.1:
            data += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 100)))
        data += encode_frame(f)
    dec = StreamDecoder(accept=[FrameType.STATE])
    out = []
    i = 0
    while i < len(data):       # arbitrary chunking
        n = rng.randrange(1, 64)
        out += dec.feed(bytes(data[i:i + n]))
        i += n
    # Every decoded frame is one that was sent, in order; a garbage burst costs at most the next frame.
    assert out == [f for f in frames if f in out]
    bursts = dec.counters.frames_bad
    assert len(out) >= len(frames) - bursts and bursts > 5
    assert dec.counters.frames_ok == len(out)


def test_stream_rejects_unaccepted_type():
    dec = StreamDecoder(accept=[FrameType.STATE])
    assert dec.feed(encode_frame(CommandFrame(1, (1, 2, 3)))) == []
    assert dec.counters.bad_by_reason['type'] == 1


def test_seq_newer_wraps():
    assert seq_newer(1, 0) and seq_newer(0, 65535) and seq_newer(10, 65530)
    assert not seq_newer(5, 5) and not seq_newer(4, 5) and not seq_newer(65535, 0)


def test_command_flags_pack():
    raw = CommandFrame(3, (0, 0, 0), enable=True, brake=True, latch=LatchCommand.RELEASE).payload()
    assert raw[6] == 0x01 | 0x02 | (2 << 2)


def test_frame_error_names_reason():
    with pytest.raises(FrameError) as err:
        decode_block(b'\x04\x01\x02\x03')
    assert err.value.reason == BadFrameReason.SHORT


# The shared vectors file --------------------------------------------------------------------------

def _parse_vectors():
    frames, bad, streams = [], [], []
    for line in VECTORS_FILE.read_text(encoding='utf-8').splitlines():
        if not line or line.startswith('#'):
            continue
        left, wire = line.split(' = ')
        tokens = left.split()
        if tokens[0] == 'FRAME':
            frames.append((tokens[1], tokens[2], int(tokens[3]), tokens[4:], bytes.fromhex(wire)))
        elif tokens[0] == 'BAD':
            bad.append((tokens[1], tokens[2], bytes.fromhex(wire)))
        elif tokens[0] == 'STREAM':
            streams.append((tokens[1], int(tokens[2]), int(tokens[3]), bytes.fromhex(wire)))
        else:
            raise ValueError(f'unknown vector kind {tokens[0]!r}')
    return frames, bad, streams


def test_vectors_file_is_current():
    assert VECTORS_FILE.read_text(encoding='utf-8') == render_vectors(), \
        'regenerate with python -m omnifleet_core.protocol.vectors --write'


def test_vectors_frames_decode_to_their_fields():
    frames, _, _ = _parse_vectors()
    assert len(frames) == len(FRAMES) >= 8
    by_name = dict(FRAMES)
    for name, type_name, seq, fields, wire in frames:
        expected = by_name[name]
        assert expected.TYPE.name == type_name and expected.seq == seq
        assert encode_frame(expected) == wire
        assert StreamDecoder().feed(wire) == [expected]
        if isinstance(expected, HelloFrame):
            assert float(fields[0]) == expected.kp and int(fields[5]) == expected.command_timeout_ms
        if isinstance(expected, HelloAckFrame):
            assert int(fields[2]) == expected.device_id
        if isinstance(expected, StateFrame):
            assert tuple(int(v) for v in fields[1:4]) == expected.counts


def test_vectors_bad_are_rejected_for_their_reason():
    _, bad, _ = _parse_vectors()
    assert len(bad) >= 8
    for name, reason, wire in bad:
        dec = StreamDecoder()
        assert dec.feed(wire) == [], name
        assert dict(dec.counters.bad_by_reason) == {reason: 1}, name


def test_vectors_streams():
    _, _, streams = _parse_vectors()
    for name, ok, bad, data in streams:
        dec = StreamDecoder()
        dec.feed(data)
        assert (dec.counters.frames_ok, dec.counters.frames_bad) == (ok, bad), name
