"""The firmware's own logic (firmware/src/logic/, C) for the host, loaded with ctypes.

``make -C firmware host-lib`` (run by scripts/setup) builds the same C sources as the STM32 image
into ``firmware/build/host/libomnifleet_logic.so``, with ``firmware/host/host_access.c`` beside them
(sizes of the structures and readers of the fields the simulation records; no logic). ``FirmwareBoard``
is one board's logic: the stream decoder and the controller (HELLO validation, the command watchdog,
counter extension, the wheel PIDs, STATE frames), called the way ``firmware/src/hw/main.c`` calls it.
Its clock is the MCU's u32 microsecond clock.

The library path: the ``path`` argument, else ``$OMNIFLEET_FIRMWARE_LIB``, else the default build.
"""
from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[4]
DEFAULT_LIBRARY = REPO_ROOT / 'firmware' / 'build' / 'host' / 'libomnifleet_logic.so'
LIBRARY_ENV = 'OMNIFLEET_FIRMWARE_LIB'

# of_drive_mode_t, of_wd_state_t, of_accept_t (firmware/src/logic/*.h)
DRIVE_COAST, DRIVE_RUN, DRIVE_BRAKE = 0, 1, 2
WD_IDLE, WD_ACTIVE, WD_TIMEOUT = 0, 1, 2
_ACCEPT_HOST_TO_MCU = 1
FRAME_HELLO, FRAME_COMMAND = 0x01, 0x02


class FirmwareLibraryMissing(FileNotFoundError):
    """The host build of the firmware logic is not there."""


def library_path(path: str | os.PathLike | None = None) -> Path:
    """Which library ``load_library`` would load."""
    return Path(path or os.environ.get(LIBRARY_ENV) or DEFAULT_LIBRARY)


@lru_cache(maxsize=None)
def _load(path: Path) -> ctypes.PyDLL:
    if not path.is_file():
        raise FirmwareLibraryMissing(
            f'the firmware logic for the host is not built: {path} is missing. Build it with '
            f'`make -C {REPO_ROOT / "firmware"} host-lib` (scripts/setup does it), or point '
            f'${LIBRARY_ENV} at a build of it')
    # PyDLL: the calls keep the GIL. They take microseconds; releasing and re-taking the GIL around
    # each (CDLL) would make every call wait for the other threads' switch interval (up to 5 ms).
    lib = ctypes.PyDLL(str(path))
    c_p, u8, u16, u32, i16 = ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_int16
    i_p = ctypes.POINTER(ctypes.c_int)
    sigs = {
        'ofh_controller_size': ([], ctypes.c_size_t),
        'ofh_decoder_size': ([], ctypes.c_size_t),
        'ofh_frame_size': ([], ctypes.c_size_t),
        'ofh_max_wire': ([], ctypes.c_size_t),
        'ofh_watchdog_bound_ms': ([], u32),
        'ofh_firmware_version': ([], u32),
        'ofh_frame_type': ([c_p], u8),
        'ofh_frame_seq': ([c_p], u16),
        'ofh_ack_result': ([c_p], u8),
        'ofh_outputs': ([c_p, ctypes.POINTER(ctypes.c_float), i_p], ctypes.c_int),
        'ofh_configured': ([c_p], ctypes.c_int),
        'ofh_watchdog': ([c_p, ctypes.POINTER(u32), ctypes.POINTER(u32), ctypes.POINTER(u32), i_p,
                          ctypes.POINTER(u16)], ctypes.c_int),
        'ofh_command': ([c_p, ctypes.POINTER(i16)], ctypes.c_int),
        'ofh_decoder_frames_bad': ([c_p], u32),
        'ofh_decoder_frames_ok': ([c_p], u32),
        'ofh_poll': ([c_p, u32], ctypes.c_int),
        'ofh_poll_ms': ([c_p, u32, u32, i_p], u32),
        'of_ctrl_init': ([c_p, u32, ctypes.POINTER(u16), ctypes.c_bool], None),
        'of_decoder_init': ([c_p, ctypes.c_int], None),
        'of_decoder_push': ([c_p, u8, c_p], ctypes.c_bool),
        'of_ctrl_on_frame': ([c_p, c_p, u32, c_p], ctypes.c_bool),
        'of_ctrl_set_bad_frames': ([c_p, u32], None),
        'of_ctrl_poll': ([c_p, u32], None),
        'of_ctrl_tick': ([c_p, u32, ctypes.POINTER(u16)], None),
        'of_ctrl_state': ([c_p, u32, i16, ctypes.c_bool, ctypes.c_bool, c_p], None),
        'of_frame_encode': ([c_p, ctypes.POINTER(u8), ctypes.c_size_t], ctypes.c_size_t),
    }
    for name, (args, res) in sigs.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res
    return lib


def load_library(path: str | os.PathLike | None = None) -> ctypes.PyDLL:
    """The host build of the firmware logic; ``FirmwareLibraryMissing`` says how to build it."""
    return _load(library_path(path).resolve())


@dataclass(frozen=True)
class WatchdogView:
    state: int              # WD_IDLE / WD_ACTIVE / WD_TIMEOUT
    timeouts: int           # how many times the fault latched since the last HELLO
    timeout_us: int
    last_command_us: int
    have_seq: bool
    last_seq: int


@dataclass(frozen=True)
class Received:
    """One valid frame the decoder completed, and what the controller made of it."""

    type: int
    seq: int
    reply: bytes | None     # wire bytes to send back (HELLO_ACK), or None
    hello_ok: bool | None   # for a HELLO: accepted
    applied: bool           # for a COMMAND: accepted by the command watchdog (newer, configured)


class FirmwareBoard:
    """One board's logic state (of_controller_t + of_decoder_t) in the C library."""

    def __init__(self, device_id: int, raw_counts: tuple[int, int, int], reset_by_iwdg: bool = False,
                 library: str | os.PathLike | None = None):
        lib = self.lib = load_library(library)
        self._ctrl = ctypes.create_string_buffer(lib.ofh_controller_size())
        self._dec = ctypes.create_string_buffer(lib.ofh_decoder_size())
        self._frame = ctypes.create_string_buffer(lib.ofh_frame_size())
        self._reply = ctypes.create_string_buffer(lib.ofh_frame_size())
        self._wire = (ctypes.c_uint8 * lib.ofh_max_wire())()
        self._raw = (ctypes.c_uint16 * 3)()
        self._duty = (ctypes.c_float * 3)()
        self._int = ctypes.c_int()
        self._targets = (ctypes.c_int16 * 3)()
        self.watchdog_bound_ms = int(lib.ofh_watchdog_bound_ms())
        self.firmware_version = int(lib.ofh_firmware_version())
        self._set_raw(raw_counts)
        lib.of_ctrl_init(self._ctrl, device_id & 0xFFFFFFFF, self._raw, reset_by_iwdg)
        lib.of_decoder_init(self._dec, _ACCEPT_HOST_TO_MCU)

    def _set_raw(self, raw_counts) -> None:
        for i in range(3):
            self._raw[i] = int(raw_counts[i]) & 0xFFFF

    def _encoded(self, frame) -> bytes:
        n = self.lib.of_frame_encode(frame, self._wire, len(self._wire))
        return bytes(self._wire[:n])

    def receive(self, data: bytes, now_us: int) -> list[Received]:
        """UART bytes in at ``now_us`` (main.c's receive loop); the frames they completed."""
        lib, now = self.lib, now_us & 0xFFFFFFFF
        out = []
        for byte in data:
            if not lib.of_decoder_push(self._dec, byte, self._frame):
                continue
            ftype, seq = lib.ofh_frame_type(self._frame), lib.ofh_frame_seq(self._frame)
            before = self.watchdog() if ftype == FRAME_COMMAND else None
            reply = None
            if lib.of_ctrl_on_frame(self._ctrl, self._frame, now, self._reply):
                reply = self._encoded(self._reply)
            applied = False
            if before is not None:
                after = self.watchdog()
                applied = (after.have_seq and not before.have_seq) or after.last_seq != before.last_seq
            hello_ok = lib.ofh_ack_result(self._reply) == 0 if ftype == FRAME_HELLO else None
            out.append(Received(ftype, seq, reply, hello_ok, applied))
        lib.of_ctrl_set_bad_frames(self._ctrl, lib.ofh_decoder_frames_bad(self._dec))
        return out

    def poll(self, now_us: int) -> tuple[int, int]:
        """The 1 kHz command watchdog and drive mode (of_ctrl_poll); returns (drive mode, watchdog
        state) after it."""
        bits = self.lib.ofh_poll(self._ctrl, now_us & 0xFFFFFFFF)
        return bits & 3, bits >> 2

    def poll_ms(self, first_us: int, n: int) -> tuple[int, int, int]:
        """Up to ``n`` 1 kHz polls from ``first_us`` (1 ms apart), stopping after the first that changes
        the drive mode or the watchdog state: (polls run, drive mode, watchdog state)."""
        done = self.lib.ofh_poll_ms(self._ctrl, first_us & 0xFFFFFFFF, n, ctypes.byref(self._int))
        return int(done), self._int.value & 3, self._int.value >> 2

    def tick(self, now_us: int, raw_counts: tuple[int, int, int]) -> None:
        """The 100 Hz control step on the raw 16-bit encoder counters."""
        self._set_raw(raw_counts)
        self.lib.of_ctrl_tick(self._ctrl, now_us & 0xFFFFFFFF, self._raw)

    def state_frame(self, now_us: int, gyro_z_mrad_s: int, gyro_ok: bool, latch_sensed: bool) -> bytes:
        """The wire bytes of the STATE frame to send now (takes the next sequence number)."""
        gyro = max(-32768, min(32767, int(gyro_z_mrad_s)))
        self.lib.of_ctrl_state(self._ctrl, now_us & 0xFFFFFFFF, gyro, gyro_ok, latch_sensed, self._frame)
        return self._encoded(self._frame)

    def outputs(self) -> tuple[int, tuple[float, float, float], bool]:
        """(drive mode, duty per wheel [-1, 1], latch actuator on): what the board puts on its pins."""
        mode = self.lib.ofh_outputs(self._ctrl, self._duty, ctypes.byref(self._int))
        return mode, (self._duty[0], self._duty[1], self._duty[2]), bool(self._int.value)

    @property
    def configured(self) -> bool:
        return bool(self.lib.ofh_configured(self._ctrl))

    @property
    def frames_bad(self) -> int:
        return int(self.lib.ofh_decoder_frames_bad(self._dec))

    def watchdog(self) -> WatchdogView:
        t, to, last, seq = ctypes.c_uint32(), ctypes.c_uint32(), ctypes.c_uint32(), ctypes.c_uint16()
        have = ctypes.c_int()
        state = self.lib.ofh_watchdog(self._ctrl, ctypes.byref(t), ctypes.byref(to), ctypes.byref(last),
                                      ctypes.byref(have), ctypes.byref(seq))
        return WatchdogView(state, t.value, to.value, last.value, bool(have.value), seq.value)

    def command(self) -> tuple[tuple[int, int, int], bool, bool, int]:
        """The last accepted COMMAND: (targets [counts/s], enable, brake, latch command)."""
        bits = self.lib.ofh_command(self._ctrl, self._targets)
        return tuple(self._targets), bool(bits & 1), bool(bits & 2), (bits >> 2) & 3
