"""omnifleet replay: republish a recorded bag on a ROS domain, like ``ros2 bag play``.

    scripts/omnifleet replay runs/<stamp>/bag_warehouse --domain 7 [--rate 2] [--loop] [--clock]
        [--topics /tf /tf_static ...]

Reads the bag (rosbag2, MCAP or sqlite3) with ``rosbags`` and publishes every message's serialized
bytes as recorded, at the recorded intervals (divided by ``--rate``), on ``--domain`` (default: this
shell's ROS_DOMAIN_ID). The latched topics (/tf_static, the robot descriptions, /map, the fleet's
couplings and markers) are published transient local, so a viewer that starts later still gets them.
``--clock`` also publishes /clock (rosgraph_msgs/Clock, the recorded time, 100 Hz): a viewer with
``use_sim_time`` then takes the bag's stamps as now (RViz: ``--ros-args -p use_sim_time:=true``).
Prints ``replay: playing N messages on M topics`` when it starts and ``replay: done`` at the end.
"""
from __future__ import annotations

import importlib
import os
import sys
import time
from pathlib import Path

COMMAND = 'replay'
HELP = 'republish a recorded bag on a ROS domain (like ros2 bag play)'
LATCHED_TOPICS = ('/tf_static', '/map', '/fleet/couplings', '/fleet/markers')
LATCHED_SUFFIXES = ('/robot_description',)


def add_arguments(parser) -> None:
    parser.add_argument('bag', help='rosbag2 directory (e.g. runs/<stamp>/bag_warehouse)')
    parser.add_argument('--domain', type=int, default=None,
                        help='ROS_DOMAIN_ID to publish on (default: the environment\'s, else 0)')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1)')
    parser.add_argument('--loop', action='store_true', help='play again from the start at the end')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock with the recorded time (for use_sim_time viewers)')
    parser.add_argument('--topics', nargs='*', default=[], help='only these topics (default: all)')


def latched(topic: str) -> bool:
    return topic in LATCHED_TOPICS or topic.endswith(LATCHED_SUFFIXES)


def message_class(type_name: str):
    """The rclpy message class of 'pkg/msg/Name' (None when this workspace lacks the package)."""
    package, kind, name = type_name.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        return None


def run(args) -> int:
    if not Path(args.bag).is_dir():
        print(f'{args.bag}: not a bag directory', file=sys.stderr)
        return 2
    if not (args.rate > 0):
        print(f'--rate: must be > 0, got {args.rate}', file=sys.stderr)
        return 2
    domain = args.domain if args.domain is not None else int(os.environ.get('ROS_DOMAIN_ID', '0'))
    if not 0 <= domain <= 232:
        print(f'--domain: must be in 0..232, got {domain}', file=sys.stderr)
        return 2
    import rclpy
    from omnifleet_ros import qos as qos_table
    from rosbags.rosbag2 import Reader
    from rosgraph_msgs.msg import Clock

    rclpy.init(domain_id=domain)
    node = rclpy.create_node('omnifleet_replay')
    try:
        with Reader(args.bag) as reader:
            connections = [c for c in reader.connections
                           if not args.topics or c.topic in args.topics]
            publishers = {}
            for c in connections:
                cls = message_class(c.msgtype)
                if cls is None:
                    print(f'replay: {c.topic}: type {c.msgtype} is not installed here: skipped',
                          flush=True)
                    continue
                qos = (qos_table.RECORD_LATCHED if latched(c.topic) else qos_table.RECORD).profile()
                publishers[c.id] = node.create_publisher(cls, c.topic, qos)
            clock_pub = qos_table.publisher(node, Clock, '/clock', 'clock') if args.clock else None
            wanted = [c for c in connections if c.id in publishers]
            count = sum(c.msgcount for c in wanted)
            print(f'replay: playing {count} messages on {len(wanted)} topics of {args.bag} '
                  f'on domain {domain} at {args.rate:g}x', flush=True)
            while True:
                start_wall, start_bag, last_clock = None, None, -1.0
                for connection, t_ns, data in reader.messages(connections=wanted):
                    if start_wall is None:
                        start_wall, start_bag = time.monotonic(), t_ns
                    due = start_wall + (t_ns - start_bag) * 1e-9 / args.rate
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    if clock_pub is not None and time.monotonic() - last_clock >= 0.01:
                        last_clock = time.monotonic()
                        msg = Clock()
                        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
                        clock_pub.publish(msg)
                    publishers[connection.id].publish(data)
                if not args.loop:
                    break
            # Latched messages stay available to late subscribers until the process ends.
            print('replay: done', flush=True)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
