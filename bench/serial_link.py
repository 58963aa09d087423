"""Serial link benchmark: host-side command latency and the link's byte rate against the UART.

Latency is measured from a new command to its COMMAND frame arriving at the simulated MCU's end of
the pseudo-terminal (one monotonic clock, one machine):
  * in-process: ``LinkDriver.set_wheel_speeds`` -> pty (codec, locking, pyserial write);
  * ROS: ``cmd_vel`` published by this process -> bridge process (serial driver) over DDS -> pty.
Each command carries distinct wheel targets, so its frame is recognised among the 50 Hz repeats.
The byte rate is what crossed the pty at the nominal frame rates (COMMAND 50 Hz, STATE 100 Hz),
compared with 115200 baud 8N1 (11520 bytes/s each way). The pty has no baud limit itself: the
serialisation delay of a real UART (16 bytes x 86.8 us = 1.4 ms for a COMMAND) adds to the latency.

    python3 bench/serial_link.py            # about 40 s; writes bench/RESULTS.md section serial_link
    python3 bench/serial_link.py --quick    # a few commands, no RESULTS.md update
"""
from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import timeit
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

from omnifleet_core.kinematics import inverse_kinematics  # noqa: E402
from omnifleet_core.protocol import CommandFrame, StateFrame, StreamDecoder, encode_frame  # noqa: E402
from omnifleet_core.protocol.host_link import HostLink, wheel_targets_counts_s  # noqa: E402
from omnifleet_core.protocol.serial_link import LinkDriver, SerialTransport  # noqa: E402
from omnifleet_core.sim.mcu import SimulatedMcu  # noqa: E402

BAUD = 115200
UART_BYTES_S = BAUD / 10        # 8N1: 10 bits per byte
PERIOD_S = 0.05                 # commands at 20 Hz, like the navigate server


def _twist(i: int) -> tuple[float, float, float]:
    return (0.05 + 0.0004 * (i % 200), 0.01, 0.1 + 0.001 * (i // 200))


def _wait_applied(mcu: SimulatedMcu, targets: tuple[int, int, int], since: int, timeout_s: float) -> float | None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        applied = mcu.applied[since:]
        for k, c in enumerate(applied):
            if c.targets_counts_s == targets:
                return mcu.applied_s[since + k]
        time.sleep(0.0002)
    return None


def _percentiles(values: list[float]) -> dict[str, float]:
    v = sorted(values)
    pick = lambda q: v[min(len(v) - 1, int(round(q * (len(v) - 1))))]  # noqa: E731
    return {'n': len(v), 'median': statistics.median(v), 'p90': pick(0.9), 'p99': pick(0.99), 'max': v[-1]}


def in_process_latency(n: int, tmp: Path) -> tuple[dict, dict]:
    mcu = SimulatedMcu(seed=1, link_path=str(tmp / 'inproc.tty')).start()
    driver = LinkDriver(SerialTransport(mcu.port), HostLink()).start()
    try:
        time.sleep(0.5)
        lat = []
        t_start, b_in0, b_out0 = time.monotonic(), mcu.stats.bytes_in, mcu.stats.bytes_out
        for i in range(n):
            w = inverse_kinematics(*_twist(i))
            since = len(mcu.applied)
            t0 = time.monotonic()
            driver.set_wheel_speeds(w)
            t1 = _wait_applied(mcu, wheel_targets_counts_s(w), since, 1.0)
            if t1 is not None:
                lat.append(t1 - t0)
            time.sleep(max(0.0, PERIOD_S - (time.monotonic() - t0)))
        elapsed = time.monotonic() - t_start
        rates = {'host_to_mcu': (mcu.stats.bytes_in - b_in0) / elapsed,
                 'mcu_to_host': (mcu.stats.bytes_out - b_out0) / elapsed,
                 'elapsed_s': elapsed}
        return _percentiles(lat), rates
    finally:
        driver.stop()
        mcu.stop()


def ros_latency(n: int, tmp: Path) -> dict:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor

    from omnifleet_ros.testing import unique_domain_id
    domain = unique_domain_id()
    mcu = SimulatedMcu(seed=2, link_path=str(tmp / 'ros.tty')).start()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-m', 'omnifleet_ros.bridge', '--ros-args',
                             '-p', 'driver:=serial', '-p', f'port:={mcu.port}'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(line.rstrip() for line in proc.stdout), daemon=True).start()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('serial_link_bench', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    pub = node.create_publisher(Twist, 'cmd_vel', 10)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and pub.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.05)
        if pub.get_subscription_count() == 0:
            raise RuntimeError('the bridge never subscribed to cmd_vel:\n' + '\n'.join(lines))
        time.sleep(0.5)
        lat = []
        for i in range(n):
            v = _twist(i + 1000)
            msg = Twist()
            msg.linear.x, msg.linear.y, msg.angular.z = v
            targets = wheel_targets_counts_s(inverse_kinematics(*v))
            since = len(mcu.applied)
            t0 = time.monotonic()
            pub.publish(msg)
            t1 = _wait_applied(mcu, targets, since, 1.0)
            if t1 is not None:
                lat.append(t1 - t0)
            time.sleep(max(0.0, PERIOD_S - (time.monotonic() - t0)))
        return _percentiles(lat)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
        mcu.stop()


def codec_cost_us() -> tuple[float, float]:
    cmd = CommandFrame(1234, (1500, -700, -800))
    state = encode_frame(StateFrame(77, 123456789, (100000, -5000, 42), (2500, -1200, 300), -15, 1233, 3, 0, 0))
    n = 5000
    enc = min(timeit.repeat(lambda: encode_frame(cmd), number=n, repeat=3)) / n * 1e6
    dec = StreamDecoder()
    dcost = min(timeit.repeat(lambda: dec.feed(state), number=n, repeat=3)) / n * 1e6
    return enc, dcost


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='few commands, do not write RESULTS.md')
    parser.add_argument('--commands', type=int, default=300, help='commands per latency run')
    args = parser.parse_args(argv)
    n = 30 if args.quick else args.commands
    with tempfile.TemporaryDirectory() as tmp:
        inproc, rates = in_process_latency(n, Path(tmp))
        ros = ros_latency(n, Path(tmp))
    enc_us, dec_us = codec_cost_us()
    load = os.getloadavg()[0]
    ms = lambda s: f'{s * 1e3:.2f}'  # noqa: E731
    cmd_bytes = len(encode_frame(CommandFrame(0, (0, 0, 0))))
    state_bytes = len(encode_frame(StateFrame(0, 0, (0, 0, 0))))
    nominal_in, nominal_out = cmd_bytes * 50, state_bytes * 100
    rows = [
        '| path | commands | median [ms] | p90 [ms] | p99 [ms] | max [ms] |',
        '| --- | --- | --- | --- | --- | --- |',
        f'| in-process: LinkDriver.set_wheel_speeds -> frame at the pty | {inproc["n"]}/{n} | '
        f'{ms(inproc["median"])} | {ms(inproc["p90"])} | {ms(inproc["p99"])} | {ms(inproc["max"])} |',
        f'| ROS: cmd_vel publish -> bridge -> frame at the pty | {ros["n"]}/{n} | '
        f'{ms(ros["median"])} | {ms(ros["p90"])} | {ms(ros["p99"])} | {ms(ros["max"])} |',
    ]
    link = [
        f'| direction | frame | nominal rate | bytes/frame | nominal [B/s] | measured [B/s] | of {UART_BYTES_S:.0f} B/s at {BAUD} 8N1 |',
        '| --- | --- | --- | --- | --- | --- | --- |',
        f'| host -> MCU | COMMAND | 50 Hz | {cmd_bytes} | {nominal_in} | {rates["host_to_mcu"]:.0f} | '
        f'{100 * rates["host_to_mcu"] / UART_BYTES_S:.1f} % |',
        f'| MCU -> host | STATE | 100 Hz | {state_bytes} | {nominal_out} | {rates["mcu_to_host"]:.0f} | '
        f'{100 * rates["mcu_to_host"] / UART_BYTES_S:.1f} % |',
    ]
    body = '\n'.join([
        '## serial_link: host-side command latency and link load',
        '',
        f'Command: `python3 bench/serial_link.py --commands {n}` (simulated MCU on a pty, 2-core machine, '
        f'1-min load average {load:.1f} during the run). Latency from a new command to its COMMAND frame at '
        'the MCU end of the pty, including the simulated MCU\'s wake-up (in the in-process row it shares '
        'the interpreter lock with the link thread); '
        f'commands at 20 Hz with distinct targets. A real UART adds {cmd_bytes * 10 / BAUD * 1e3:.2f} ms of '
        'serialisation per COMMAND.',
        '',
        *rows,
        '',
        f'Link load over {rates["elapsed_s"]:.0f} s of the in-process run (measured includes the extra '
        'COMMAND sent at once for each new command, on top of the 50 Hz repeats):',
        '',
        *link,
        '',
        f'Codec cost (Python, this machine): encode a COMMAND {enc_us:.1f} us, decode a STATE '
        f'{dec_us:.1f} us.',
    ])
    print(body)
    if not args.quick:
        from _results import write_section
        write_section('serial_link', body)
    return 0


if __name__ == '__main__':
    sys.exit(main())
