"""A ground-truth probe for the island fault tests, run inside one robot's namespace.

    island_truth.py ROBOT

Subscribes to ``/ROBOT/ground_truth`` (the simulator's true pose, nav_msgs/Odometry) over DDS inside
that robot's namespace, so it keeps hearing the robot while the robot's link to the fleet is dark,
and prints ``ready`` at the first message, then one line per message: ``truth T X Y`` with T the
receive time on time.monotonic() (the machine's clock, which every namespace shares) and the true
centre [m, map frame]. Ends at the end of its input (the test closes its stdin). A raw subscription
(the position read from the serialized message: omnifleet_ros.pose_inbox) spun by the nodes' events
executor (omnifleet_ros.node_runner): 2.0 % of a core at 50 Hz, where a deserialized message on a
SingleThreadedExecutor took 6.6 %.
"""
from __future__ import annotations

import sys
import threading
import time

import rclpy
from nav_msgs.msg import Odometry

from omnifleet_ros.node_runner import make_executor
from omnifleet_ros.pose_inbox import odometry_pose_from_cdr


def main() -> int:
    robot = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node(f'island_truth_{robot}')
    first = [True]

    def on_truth(data: bytes) -> None:
        _stamp, p = odometry_pose_from_cdr(data)
        if first[0]:
            first[0] = False
            print('ready', flush=True)
        print(f'truth {time.monotonic():.4f} {p.x:.4f} {p.y:.4f}', flush=True)

    node.create_subscription(Odometry, f'/{robot}/ground_truth', on_truth, 50, raw=True)
    executor, _spin = make_executor(events=True)
    executor.add_node(node)
    done = threading.Event()

    def watch_stdin() -> None:
        sys.stdin.read()          # the end of input: the test is done with this probe
        done.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    try:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
