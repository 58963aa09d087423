"""The simulated world runs in real time, as a robot's does while its computer is busy: a mock_bridge
that stalls (SIGSTOP, as a starved process) still moves its robot by the commanded speed over the
wall-clock time, and its plant clock (the stamps) keeps up with the wall clock. It used to cap each
step at 0.2 s: under load the robots ran slower than commanded and the controllers over-drove them."""
from __future__ import annotations

import os
import signal
import time

import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry

from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, node_command, ros_env, unique_domain_id

SPEED = 0.1          # m/s along the robot's x (its heading 0: world +x)
STALLS = 4
STALL_S = 0.6        # longer than the old 0.2 s cap; the commands keep coming, queued while it stalls


@pytest.mark.timeout(120)
def test_a_stalled_bridge_keeps_its_world_in_real_time():
    domain = unique_domain_id()
    bridge = Process(node_command('mock_bridge', '-r', '__ns:=/robot1', '-p', 'noise_profile:=ideal',
                                  '-p', 'initial_poses:=[0.25, 0.25, 0.0]',
                                  '-p', 'cmd_timeout_s:=1.0'), ros_env(domain), 'mock_bridge')
    session = None
    try:
        bridge.wait_for_line(r': ready', 60)
        session = RosSession('real_time_probe', domain, spin_period_s=0.01)
        truth = []     # (wall time [s], plant stamp [s], x [m])
        session.node.create_subscription(
            Odometry, '/robot1/ground_truth',
            lambda m: truth.append((time.time(), m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                    odometry_to_pose(m).x)), 200)
        pub = session.node.create_publisher(Twist, '/robot1/cmd_vel', 10)
        session.spin_while_not(lambda: pub.get_subscription_count() > 0 and truth, 30,
                               'the bridge on /robot1/cmd_vel and /robot1/ground_truth')
        command = Twist()
        command.linear.x = SPEED

        def drive(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                pub.publish(command)
                session.spin_for(0.05)
        drive(1.0)                       # up to speed
        start = truth[-1]
        for _ in range(STALLS):
            os.kill(bridge.pid, signal.SIGSTOP)
            try:
                drive(STALL_S)           # the commands wait in the bridge's queue
            finally:
                os.kill(bridge.pid, signal.SIGCONT)
            drive(0.5)
        end = truth[-1]
        wall, plant, moved = end[0] - start[0], end[1] - start[1], end[2] - start[2]
        print(f'\n{wall:.2f} s of wall time: plant clock {plant:.2f} s, moved {moved:.3f} m '
              f'({moved / wall:.3f} m/s commanded {SPEED})')
        # The old cap lost STALLS x (STALL_S - 0.2) = 1.6 s of the 4.4 s: a ratio near 0.64.
        assert plant / wall == pytest.approx(1.0, abs=0.08)
        assert moved / wall == pytest.approx(SPEED, rel=0.1)
    finally:
        if session is not None:
            session.close()
        if bridge.proc.poll() is None:
            os.kill(bridge.pid, signal.SIGCONT)
        assert bridge.stop(timeout_s=10) == 0
