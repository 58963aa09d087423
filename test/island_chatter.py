"""A talker or a listener for the network island tests (std_msgs/String over DDS).

    island_chatter.py talk SECONDS      publish the sender's time.monotonic() at 20 Hz
    island_chatter.py listen SECONDS    print 'heard N' once a second and 'latency P50 MAX' at the end
The monotonic clock is the machine's, shared by every namespace, so the listener measures the one-way
delay of each message.
"""
import statistics
import sys
import time

import rclpy
from std_msgs.msg import String


def main() -> int:
    role, seconds = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node(f'island_{role}')
    end = time.monotonic() + seconds
    if role == 'talk':
        pub = node.create_publisher(String, 'island_chatter', 10)
        print('talking', flush=True)
        while time.monotonic() < end:
            pub.publish(String(data=repr(time.monotonic())))
            rclpy.spin_once(node, timeout_sec=0.05)
    else:
        delays: list[float] = []
        node.create_subscription(String, 'island_chatter',
                                 lambda m: delays.append(time.monotonic() - float(m.data)), 10)
        print('listening', flush=True)
        next_report = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() >= next_report:
                print(f'heard {len(delays)}', flush=True)
                next_report += 1.0
        print(f'heard {len(delays)}', flush=True)
        if delays:
            print(f'latency {statistics.median(delays):.4f} {max(delays):.4f}', flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
