"""A message counter for the network benchmark, run inside one namespace of the island.

    island_count.py TOPIC[,TOPIC...]

Subscribes to each topic (any type, taken raw: the bytes are not decoded) with the QoS table's
recording profile (omnifleet_ros.qos.RECORD: reliable, depth 100; the types of odom, poses, ground
truth, wheel states, plans and robot modes), and prints ``ready`` once every
topic has a publisher matched. Each line read from stdin (any text) is answered with
``counts T {JSON}``: T the time of the reading on time.monotonic(), and the messages received so
far on each topic. A counter next to the publisher (in
its namespace) and one across the island's switch, read at the same moment, give the messages sent
and received over the link. Ends at the end of its input.
"""
from __future__ import annotations

import json
import queue
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from omnifleet_ros import qos


def message_type(topic: str):
    """The message class of a counted topic, by its key in the QoS table."""
    from nav_msgs.msg import Odometry, Path
    from omnifleet_interfaces.msg import RobotModes
    from sensor_msgs.msg import JointState
    types = {'odom': Odometry, 'pose': Odometry, 'ground_truth': Odometry, 'plan': Path,
             'robot_modes': RobotModes, 'wheel_states': JointState}
    key = qos.key_of(topic)
    if key not in types:
        raise SystemExit(f'island_count: {topic}: not a topic it counts ({", ".join(types)})')
    return types[key]


def main() -> int:
    topics = sys.argv[1].split(',')
    rclpy.init()
    node = rclpy.create_node('island_count')
    counts = {t: 0 for t in topics}
    for topic in topics:
        node.create_subscription(message_type(topic), topic,
                                 lambda _data, t=topic: counts.__setitem__(t, counts[t] + 1),
                                 qos.RECORD.profile(), raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [*map(lines.put, sys.stdin), lines.put(None)],
                     daemon=True).start()
    ready, said = False, time.monotonic()
    try:
        while True:
            if not ready:
                waiting = [t for t in topics if node.count_publishers(t) == 0]
                if not waiting:
                    ready = True
                    print('ready', flush=True)
                elif time.monotonic() - said > 10.0:
                    said = time.monotonic()
                    print(f'waiting for a publisher of {" ".join(waiting)}', flush=True)
            try:
                line = lines.get_nowait()
            except queue.Empty:
                executor.spin_once(timeout_sec=0.05)
                continue
            if line is None:
                break
            executor.spin_once(timeout_sec=0.0)
            print(f'counts {time.monotonic():.4f} ' + json.dumps(counts), flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
