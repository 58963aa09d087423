"""CPU cost of following N robots' 50 Hz odometry at a 10 Hz tick: a raw subscription with a callback
per message (served by the nodes' EventsExecutor, reader depth 5) against a polled one
(pose_inbox.PolledSubscription, reader depth 1, the newest taken when the tick reads it).

    . scripts/env.sh && python3 bench/pose_polling_cost.py [--robots 25] [--blocks 3] [--block-s 6]

A child process publishes N Odometry topics at 50 Hz (as bytes); this process follows them in
interleaved blocks of each kind (callback, polled, callback, ...), a 10 Hz timer reading every
robot's pose, and reports its CPU time (process_time) per block in % of one core, and the messages
the callbacks took. Prints the figures and the load average; writes nothing.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.qos import QoSProfile

from omnifleet_ros.events_executor import PolledTasksEventsExecutor
from omnifleet_ros.odometry_cdr import OdometryWriter
from omnifleet_ros.pose_inbox import PolledSubscription, PoseInbox
from omnifleet_ros.testing import unique_domain_id


def publish(n: int) -> None:
    """The child: N odometry topics at 50 Hz, as serialized bytes, until killed."""
    rclpy.init()
    signal.signal(signal.SIGTERM, lambda *_: os._exit(0))     # the parent ends it by pid
    node = rclpy.create_node('odometry_source')
    pubs = [node.create_publisher(Odometry, f'/robot{i}/odom', QoSProfile(depth=10)) for i in range(n)]
    writers = [OdometryWriter(f'robot{i}/odom', f'robot{i}/base_link') for i in range(n)]
    k = 0

    def tick():
        nonlocal k
        k += 1
        sec, nsec = divmod(time.time_ns(), 10 ** 9)
        for pub, w in zip(pubs, writers):
            pub.publish(w.serialize(sec, nsec, 0.01 * k, 1.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0))
    node.create_timer(0.02, tick)
    rclpy.spin(node)


def block(n: int, polled: bool, seconds: float, domain: int) -> tuple[float, int]:
    """One block: (CPU % of one core, messages taken by callbacks)."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node(f'follower_{int(polled)}', context=context)
        executor = PolledTasksEventsExecutor(context=context)
        executor.add_node(node)
        inboxes = [PoseInbox() for _ in range(n)]
        for i, inbox in enumerate(inboxes):
            if polled:
                inbox.follow(PolledSubscription(node, Odometry, f'/robot{i}/odom', QoSProfile(depth=1)))
            else:
                node.create_subscription(Odometry, f'/robot{i}/odom', inbox.on_raw,
                                         QoSProfile(depth=5), raw=True)
        seen = []
        node.create_timer(0.1, lambda: seen.append(sum(inbox.pose is not None for inbox in inboxes)))
        end = time.monotonic() + 30.0
        while (not seen or seen[-1] < n) and time.monotonic() < end:      # matched and flowing
            executor.spin_once(timeout_sec=0.05)
        if not seen or seen[-1] < n:
            raise RuntimeError(f'not every robot\'s odometry arrived within 30 s: {seen[-1:]}')
        taken0 = sum(inbox.count for inbox in inboxes) if not polled else 0
        t0, c0 = time.monotonic(), time.process_time()
        while time.monotonic() - t0 < seconds:
            executor.spin_once(timeout_sec=0.05)
        cpu = (time.process_time() - c0) / (time.monotonic() - t0) * 100.0
        taken = (sum(inbox.count for inbox in inboxes) - taken0) if not polled else 0
        node.destroy_node()
        return cpu, taken
    finally:
        rclpy.shutdown(context=context)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--robots', type=int, default=25)
    parser.add_argument('--blocks', type=int, default=3, help='blocks of each kind')
    parser.add_argument('--block-s', type=float, default=6.0)
    parser.add_argument('--publish', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publish:
        publish(args.robots)
        return 0
    domain = unique_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    child = subprocess.Popen([sys.executable, __file__, '--publish', '--robots', str(args.robots)],
                             env=env)
    load0 = os.getloadavg()[0]
    results = {False: [], True: []}
    try:
        for _ in range(args.blocks):
            for polled in (False, True):
                results[polled].append(block(args.robots, polled, args.block_s, domain))
    finally:
        child.terminate()
        try:
            child.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait(timeout=5.0)
    load1 = os.getloadavg()[0]
    for polled, rows in results.items():
        cpus = ', '.join(f'{c:.1f}' for c, _ in rows)
        extra = '' if polled else ('; messages taken per second: '
                                   + ', '.join(f'{t / args.block_s:.0f}' for _, t in rows))
        print(f'{"polled  " if polled else "callback"}: CPU [% of one core] per block {cpus}{extra}')
    print(f'{args.robots} robots at 50 Hz, 10 Hz reader, blocks of {args.block_s:g} s; '
          f'1-min load average {load0:.1f} before, {load1:.1f} after')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
