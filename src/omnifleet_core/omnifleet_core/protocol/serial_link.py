"""Runs a ``HostLink`` over a real serial port (pyserial) in a background thread; no ROS.

``SerialTransport`` opens the port, reopens it every ``reopen_period_s`` after it vanished (give it the
stable ``/dev/serial/by-id/...`` path), and turns every I/O error into "closed". ``LinkDriver`` reads
bytes, feeds the link, polls it every few milliseconds (HELLO retries, staleness, the 50 Hz COMMAND) and
calls back with each odometry update. ``SerialDriver`` (serial_driver.py) wraps it as a ``RobotDriver`` for the bridge node.
"""
from __future__ import annotations

import threading
import time
from typing import Callable, Sequence

import serial

from omnifleet_core.loop_thread import LoopThread
from omnifleet_core.protocol.frames import LatchCommand
from omnifleet_core.protocol.host_link import HostLink, LinkState, OdometryUpdate

READ_SLICE_S = 0.004     # the reader's longest wait, hence the poll period of the link


class SerialTransport:
    """A serial port that may vanish and come back."""

    def __init__(self, port: str, baud: int = 115200, reopen_period_s: float = 0.5):
        if not port:
            raise ValueError('serial port path is empty; pass e.g. /dev/serial/by-id/usb-...')
        self.port = port
        self.baud = baud
        self.reopen_period_s = reopen_period_s
        self._serial: serial.Serial | None = None
        self._last_try_s = -1e9
        self._lock = threading.Lock()
        self.last_error = ''

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def try_open(self, now_s: float) -> bool:
        """Open the port if it is closed and the reopen period has passed; True if it just opened."""
        if self._serial is not None or now_s - self._last_try_s < self.reopen_period_s:
            return False
        self._last_try_s = now_s
        try:
            # exclusive: a second bridge on the same port fails to open instead of stealing bytes.
            port = serial.Serial(self.port, self.baud, timeout=READ_SLICE_S, write_timeout=0.05,
                                 exclusive=True)
            port.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as exc:
            self.last_error = str(exc)
            return False
        with self._lock:
            self._serial = port
        return True

    def read(self) -> bytes | None:
        """Bytes available within READ_SLICE_S (maybe none); None if the port is (now) closed."""
        port = self._serial
        if port is None:
            return None
        try:
            waiting = port.in_waiting
            return port.read(max(1, waiting))
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            self.last_error = str(exc)
            self.close()
            return None

    def write(self, data: bytes) -> bool:
        port = self._serial
        if port is None or not data:
            return False
        try:
            port.write(data)
            return True
        except serial.SerialTimeoutException:
            return False       # the far end does not read: drop, the next frame carries the state
        except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
            self.last_error = str(exc)
            self.close()
            return False

    def close(self) -> None:
        with self._lock:
            port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass


class LinkDriver:
    """A ``HostLink`` on a ``SerialTransport``, run by one reader thread."""

    def __init__(self, transport: SerialTransport, link: HostLink,
                 on_update: Callable[[OdometryUpdate], None] | None = None,
                 on_state: Callable[[LinkState, LinkState], None] | None = None,
                 on_write: Callable[[bytes, float], None] | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.transport = transport
        self.link = link
        self.on_update = on_update
        self.on_state = on_state
        self.on_write = on_write
        self.clock = clock
        self.lock = threading.Lock()        # guards self.link
        self._loop = LoopThread('serial-link', self._pass)

    def start(self) -> 'LinkDriver':
        self._loop.start()
        return self

    def stop(self) -> None:
        self._loop.stop()
        self.transport.close()

    def set_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float],
                         latch: LatchCommand = LatchCommand.HOLD) -> None:
        """New wheel targets [rad/s], sent at once (and then every 20 ms by the link)."""
        with self.lock:
            now = self.clock()
            self._write(self.link.set_wheel_speeds(wheel_speeds_rad_s, now, latch), now)

    def set_latch(self, latch: LatchCommand) -> None:
        """Command the docking latch, sent at once (and in every COMMAND after)."""
        with self.lock:
            now = self.clock()
            self._write(self.link.set_latch(latch, now), now)

    def _write(self, data: bytes, now: float) -> None:
        if data and self.transport.write(data) and self.on_write is not None:
            self.on_write(data, now)

    def _pass(self) -> None:
        """One pass of the read loop: (re)open the port, or read, feed the link and poll it."""
        before = self.link.state
        if not self.transport.is_open:
            now = self.clock()
            if self.link.state is not LinkState.DISCONNECTED:
                # Closed by a failed write, not seen by a read: the link must still hear it.
                with self.lock:
                    self.link.on_close(now)
            if self.transport.try_open(now):
                with self.lock:
                    self._write(self.link.on_open(now), now)
            else:
                time.sleep(0.02)
            self._notify(before)
            return
        data = self.transport.read()
        now = self.clock()
        updates = []
        with self.lock:
            if data is None:
                self.link.on_close(now)
            else:
                if data:
                    updates = self.link.on_bytes(data, now)
                self._write(self.link.poll(now), now)
        if self.on_update is not None:
            for update in updates:
                self.on_update(update)
        self._notify(before)

    def _notify(self, before: LinkState) -> None:
        after = self.link.state
        if after is not before and self.on_state is not None:
            self.on_state(before, after)
