"""omnifleet link-check: talk to a motor controller directly (no ROS) and report the link.

    scripts/omnifleet link-check /dev/serial/by-id/usb-...  [--seconds 3] [--wheel 1 --speed 2.0]

Opens the port, does the HELLO handshake, then for ``--seconds`` reads STATE frames (and, with
``--wheel N``, drives that one wheel at ``--speed`` rad/s: lift the robot first). Prints the firmware
version and device id, the STATE frame rate on the MCU clock, each wheel's counts, the gyro rate, the
status flags and the bad frames seen by each side. For bring-up (firmware/README.md) and for checking a
cable. Exit codes: 0 link OK and no bad frames, 1 no handshake or no STATE frames, 3 the link works but
frames were lost or corrupted, 2 bad arguments.
"""
from __future__ import annotations

import math
import sys
import time

COMMAND = 'link-check'
HELP = 'talk to a motor controller over its serial port (no ROS): handshake, counts, link errors'


def add_arguments(parser) -> None:
    parser.add_argument('port', help='serial device, e.g. /dev/serial/by-id/usb-... or /dev/serial0')
    parser.add_argument('--baud', type=int, default=115200, help='baud rate (default 115200)')
    parser.add_argument('--seconds', type=float, default=3.0, help='how long to listen (default 3)')
    parser.add_argument('--wheel', type=int, choices=(1, 2, 3), help='drive this wheel during the check')
    parser.add_argument('--speed', type=float, default=2.0, help='its speed [rad/s] (default 2.0)')


def run(args) -> int:
    from omnifleet_core.protocol import StatusFlags
    from omnifleet_core.protocol.host_link import HostLink, LinkState
    from omnifleet_core.protocol.serial_link import LinkDriver, SerialTransport

    if not (math.isfinite(args.seconds) and args.seconds > 0) or not math.isfinite(args.speed):
        print('--seconds must be > 0 and --speed finite', file=sys.stderr)
        return 2
    try:
        transport = SerialTransport(args.port, args.baud)
    except ValueError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    states = []
    driver = LinkDriver(transport, HostLink(), on_update=lambda u: states.append(u.state)).start()
    try:
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and driver.link.state is not LinkState.OK:
            time.sleep(0.02)
        link = driver.link
        if link.state is not LinkState.OK:
            why = transport.last_error or f'link state {link.state.value}'
            print(f'{args.port}: no handshake within 2 s ({why}); hellos sent {link.stats.hellos_sent}, '
                  f'STATE frames {link.stats.state_frames}', file=sys.stderr)
            return 1
        print(f'{args.port}: firmware {link.firmware_version >> 8}.{link.firmware_version & 0xFF}, '
              f'device 0x{link.device_id:08x}')
        first = len(states)
        end = time.monotonic() + args.seconds
        while time.monotonic() < end:
            if args.wheel:
                w = [0.0, 0.0, 0.0]
                w[args.wheel - 1] = args.speed
                driver.set_wheel_speeds(w)
            time.sleep(0.05)
        driver.set_wheel_speeds((0.0, 0.0, 0.0))
        time.sleep(0.05)
        window = states[first:]
        if len(window) < 2:
            print('no STATE frames after the handshake', file=sys.stderr)
            return 1
        a, b = window[0], window[-1]
        span_s = ((b.mcu_time_us - a.mcu_time_us) % 2**32) * 1e-6
        s = link.stats
        sent = (b.seq - a.seq) % 2**16 + 1
        print(f'STATE frames: {sent} sent by the MCU in {span_s:.2f} s of its clock '
              f'({(sent - 1) / span_s if span_s > 0 else 0:.1f} Hz, nominal 100), {len(window)} received')
        for i in range(3):
            d = (b.counts[i] - a.counts[i] + 2**31) % 2**32 - 2**31
            peak = max((f.duties[i] for f in window), key=abs)
            print(f'wheel{i + 1}: counts {b.counts[i]:+d} ({d:+d} during the check, '
                  f'{d / span_s if span_s > 0 else 0:+.0f} counts/s), peak duty {peak / 100:+.1f} %')
        gyro = sum(f.gyro_z_rad_s for f in window) / len(window)
        flags = ', '.join(f.name for f in StatusFlags if b.status & f) or 'none'
        print(f'gyro z: mean {gyro:+.4f} rad/s; status: {flags}')
        print(f'bad frames: host saw {s.frames_bad} ({dict(s.bad_by_reason) or "none"}), '
              f'{s.state_frames_missed} STATE frames missing; MCU saw {b.bad_frames}')
        return 0 if s.frames_bad == 0 and s.state_frames_missed == 0 and b.bad_frames == 0 else 3
    finally:
        driver.stop()
