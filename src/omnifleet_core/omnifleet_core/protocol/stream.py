"""A stream decoder: bytes in, valid frames out; bad blocks are counted and skipped.

Bytes are collected up to the next 0x00 delimiter; that block is COBS-decoded and checked (CRC,
version, type, length). A bad block is dropped whole and decoding resumes at the next delimiter, so one
corrupted byte costs exactly the frame it hit. A run longer than any valid frame is dropped as one
OVERFLOW and the decoder waits for the next delimiter. Empty blocks (repeated delimiters) are ignored.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable

from omnifleet_core.protocol.frames import (BadFrameReason, Frame, FrameError,
                                            FrameType, decode_block)


# Longest block kept before it counts as an OVERFLOW: above the longest frame (39 bytes encoded), so a
# frame that is a few bytes too long is reported as a LENGTH error, and small enough for the MCU's RAM.
MAX_BLOCK = 64


@dataclass
class LinkCounters:
    """What a decoder has seen so far."""

    bytes_in: int = 0
    frames_ok: int = 0
    frames_bad: int = 0
    bad_by_reason: Counter = field(default_factory=Counter)


class StreamDecoder:
    """Feed it bytes as they arrive; it returns the valid frames of the types it accepts."""

    def __init__(self, accept: Iterable[FrameType] | None = None, max_block: int = MAX_BLOCK):
        self.accept = frozenset(accept) if accept is not None else frozenset(FrameType)
        self.max_block = max_block
        self.counters = LinkCounters()
        self._buffer = bytearray()
        self._discarding = False

    def discard_partial(self) -> None:
        """Forget a partly received block (the port was reopened); counters are kept. A reopen that
        starts mid-frame costs that one frame, counted as bad."""
        self._buffer.clear()
        self._discarding = False

    def _bad(self, reason: BadFrameReason) -> None:
        self.counters.frames_bad += 1
        self.counters.bad_by_reason[reason.value] += 1

    def feed(self, data: bytes) -> list[Frame]:
        frames: list[Frame] = []
        self.counters.bytes_in += len(data)
        start = 0
        while True:
            end = data.find(0, start)
            if end < 0:
                self._append(data[start:])
                return frames
            self._append(data[start:end])
            if self._discarding:
                self._discarding = False
            elif self._buffer:
                frame = self._finish(bytes(self._buffer))
                if frame is not None:
                    frames.append(frame)
            self._buffer.clear()
            start = end + 1

    def _append(self, chunk: bytes) -> None:
        if self._discarding or not chunk:
            return
        self._buffer += chunk
        if len(self._buffer) > self.max_block:
            self._bad(BadFrameReason.OVERFLOW)
            self._buffer.clear()
            self._discarding = True

    def _finish(self, block: bytes) -> Frame | None:
        try:
            frame = decode_block(block)
        except FrameError as exc:
            self._bad(exc.reason)
            return None
        if frame.TYPE not in self.accept:
            self._bad(BadFrameReason.TYPE)
            return None
        self.counters.frames_ok += 1
        return frame
