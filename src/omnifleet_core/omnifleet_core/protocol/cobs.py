"""Consistent Overhead Byte Stuffing (COBS): frames without any 0x00 byte, so 0x00 can delimit them.

Cheshire and Baker, "Consistent Overhead Byte Stuffing", IEEE/ACM Trans. Networking 7(2), 1999.
An encoded block is at most ``len(data) + len(data) // 254 + 1`` bytes long.
"""
from __future__ import annotations


class CobsError(ValueError):
    """The bytes are not a valid COBS encoding."""


def cobs_encode(data: bytes) -> bytes:
    """Encode ``data`` so that the result contains no 0x00 byte (the delimiter is not appended)."""
    out = bytearray()
    code_index = 0
    out.append(0)           # placeholder for the first code byte
    code = 1
    for byte in data:
        if byte == 0:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
            continue
        out.append(byte)
        code += 1
        if code == 0xFF:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
    out[code_index] = code
    return bytes(out)


def cobs_decode(block: bytes) -> bytes:
    """Decode one COBS block (without its delimiter); raises CobsError on a malformed block."""
    out = bytearray()
    i = 0
    n = len(block)
    while i < n:
        code = block[i]
        if code == 0:
            raise CobsError(f'zero byte inside a COBS block at offset {i}')
        end = i + code
        if end > n:
            raise CobsError(f'COBS code {code} at offset {i} runs past the block end ({n} bytes)')
        chunk = block[i + 1:end]
        if 0 in chunk:
            raise CobsError(f'zero byte inside a COBS block near offset {i}')
        out += chunk
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)
