"""The bridge with the serial driver as a real process over DDS, talking to the simulated STM32 on a pty.

The simulated MCU runs in this test process (the firmware's C behind a pty); the bridge is started
with ``python -m omnifleet_ros.bridge -p driver:=serial`` in its own ROS domain and ended by its pid.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.sim.mcu import LinkFaults, SimulatedMcu  # noqa: E402
from omnifleet_ros.conversions import odometry_seed, odometry_to_pose  # noqa: E402
from omnifleet_ros.testing import unique_domain_id  # noqa: E402


class Bridge:
    def __init__(self, port: str, domain: int, namespace: str = 'robot1'):
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   PYTHONUNBUFFERED='1')
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'omnifleet_ros.bridge', '--ros-args', '-r', f'__ns:=/{namespace}',
             '-p', 'driver:=serial', '-p', f'port:={port}', '-p', 'initial_pose:=[1.0, 2.0, 0.5]'],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any('bridge: ready' in line for line in self.lines):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise RuntimeError('bridge did not start:\n' + '\n'.join(self.lines))

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)


@pytest.mark.timeout(120)
def test_serial_bridge_drives_and_reports_the_link(tmp_path):
    domain = unique_domain_id()
    switch_closed = threading.Event()      # the latch switch wired to the simulated MCU
    mcu = SimulatedMcu(faults=LinkFaults(corrupt=0.01, drop=0.01), seed=7,
                       link_path=str(tmp_path / 'usb-omnifleet-mcu'),
                       latch_sensor=switch_closed.is_set).start()
    bridge = Bridge(mcu.port, domain)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('serial_bridge_test', context=ctx)
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    odoms: list[Odometry] = []
    wheels: list[JointState] = []
    imus: list[Imu] = []
    diags: list[tuple[float, DiagnosticStatus]] = []
    node.create_subscription(Odometry, '/robot1/odom', odoms.append, 50)
    node.create_subscription(JointState, '/robot1/wheel_states', wheels.append, 50)
    node.create_subscription(Imu, '/robot1/imu', imus.append, 50)
    node.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda m: diags.extend((time.monotonic(), s) for s in m.status
                                                    if s.name == 'robot1/bridge: link'), 50)
    latch: list[bool] = []
    node.create_subscription(Bool, '/robot1/latch_engaged', lambda m: latch.append(m.data), 10)
    latch_srv = node.create_client(SetBool, '/robot1/latch')
    cmd = node.create_publisher(Twist, '/robot1/cmd_vel', 10)

    def spin_for(seconds: float, twist: Twist | None = None) -> None:
        end = time.monotonic() + seconds
        next_pub = 0.0
        while time.monotonic() < end:
            if twist is not None and time.monotonic() >= next_pub:
                cmd.publish(twist)
                next_pub = time.monotonic() + 0.05
            executor.spin_once(timeout_sec=0.01)

    try:
        bridge.wait_ready()
        deadline = time.monotonic() + 45        # DDS discovery can be slow on a loaded machine
        while time.monotonic() < deadline and not (odoms and diags and diags[-1][1].level == DiagnosticStatus.OK):
            executor.spin_once(timeout_sec=0.05)
        assert odoms and diags, 'no odom or diagnostics from the bridge:\n' + '\n'.join(bridge.lines)
        first = odoms[-1]
        assert first.header.frame_id == 'robot1/odom' and first.child_frame_id == 'robot1/base_link'
        assert (first.pose.pose.position.x, first.pose.pose.position.y) == pytest.approx((1.0, 2.0))
        start_true = mcu.plant.true_pose()

        twist = Twist()
        twist.linear.x, twist.angular.z = 0.12, 0.3
        spin_for(2.0, twist)
        spin_for(0.8)                     # no cmd_vel: zeroed after 0.5 s
        # The bridge's driver zeroes the targets 0.5 s after the last cmd_vel it received (bounded
        # wait: on a loaded machine the last cmd_vel and the MCU's thread both come late).
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and mcu.applied[-1].targets_counts_s != (0, 0, 0):
            spin_for(0.05)
        assert mcu.applied[-1].targets_counts_s == (0, 0, 0) and not mcu.applied[-1].brake
        # The firmware's PID brings the wheels to rest against the motors' lag; at a zero target it
        # hunts by about a count per control step (the quantized speed it measures): 0.05 rad/s is
        # 1.5 mm/s at the rim.
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and max(abs(w) for w in mcu.plant.wheel_speeds) >= 0.05:
            spin_for(0.05)
        assert max(abs(w) for w in mcu.plant.wheel_speeds) < 0.05, mcu.plant.wheel_speeds
        spin_for(0.2)                     # the odometry of the robot at rest
        o = odoms[-1]
        true = mcu.plant.true_pose()
        # Odometry (odom frame, started at 1, 2, 0.5) moved like the truth (map frame, started at 0).
        moved_true = math.hypot(true.x - start_true.x, true.y - start_true.y)
        moved_odom = math.hypot(o.pose.pose.position.x - 1.0, o.pose.pose.position.y - 2.0)
        assert moved_true > 0.15
        assert moved_odom == pytest.approx(moved_true, abs=0.005)
        yaw = 2 * math.atan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w) - 0.5
        assert yaw == pytest.approx(true.theta - start_true.theta, abs=0.01)
        assert wheels and [n for n in wheels[-1].name] == ['robot1/wheel1', 'robot1/wheel2', 'robot1/wheel3']
        assert imus and any(abs(m.angular_velocity.z - 0.3) < 0.02 for m in imus)
        # A re-seed of the odometry through the serial driver: the next odometry goes on from it (the
        # robot at rest; the firmware's PID hunts by about a count, 0.05 mm at the rim).
        seeds = node.create_publisher(PoseWithCovarianceStamped, '/robot1/set_odometry', 10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and seeds.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.05)
        seed = Pose2D(o.pose.pose.position.x - 0.06, o.pose.pose.position.y + 0.03, 0.2)
        seeds.publish(odometry_seed('robot1/odom', seed, node.get_clock().now().to_msg()))
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and odometry_to_pose(odoms[-1]).distance_to(seed) > 0.001:
            executor.spin_once(timeout_sec=0.05)
        assert odometry_to_pose(odoms[-1]).distance_to(seed) <= 0.001, odometry_to_pose(odoms[-1])
        assert odometry_to_pose(odoms[-1]).theta == pytest.approx(0.2, abs=0.001)

        # An outage: the bridge reports the link stale, then OK again by itself.
        # (1 s: the bridge calls the link stale after 0.1 s; the rest is margin for a loaded machine.)
        t_out = time.monotonic()
        mcu.outage(1.0)
        spin_for(1.0, twist)

        def levels():
            return [(t - t_out, s.level, s.message) for t, s in diags if t >= t_out]

        def recovered() -> bool:      # ERROR, then OK after it
            seen = [lvl for _, lvl, _ in levels()]
            return DiagnosticStatus.ERROR in seen and seen[-1] == DiagnosticStatus.OK
        end = time.monotonic() + 5
        while time.monotonic() < end and not recovered():
            spin_for(0.05, twist)
        levels = levels()
        stale = [t for t, lvl, _ in levels if lvl == DiagnosticStatus.ERROR]
        assert stale and stale[0] < 1.0, levels       # during the 1 s outage
        assert levels[-1][1] == DiagnosticStatus.OK, levels
        # The docking latch: commanded through the service; latch_engaged is the switch, not the
        # actuator: armed with the switch open it stays false, it turns true when the switch closes.
        assert latch and latch[-1] is False
        assert latch_srv.wait_for_service(timeout_sec=10)
        future = latch_srv.call_async(SetBool.Request(data=True))
        end = time.monotonic() + 5
        while time.monotonic() < end and not (future.done() and mcu.latch_actuator_on):
            executor.spin_once(timeout_sec=0.05)
        assert future.done() and future.result().success, future.result()
        assert mcu.latch_actuator_on
        seen = len(latch)
        end = time.monotonic() + 5         # latch_engaged is republished at 1 Hz
        while time.monotonic() < end and len(latch) <= seen:
            spin_for(0.05)
        assert len(latch) > seen and not any(latch), latch
        switch_closed.set()
        end = time.monotonic() + 5
        while time.monotonic() < end and not latch[-1]:
            executor.spin_once(timeout_sec=0.05)
        assert latch[-1] is True
        values = {kv.key: kv.value for kv in diags[-1][1].values}
        assert int(values['stale_events']) >= 1 and int(values['frames_ok']) > 100
        assert values['state'] == 'ok' and values['firmware_version'] == '1.0'
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        bridge.stop()
        mcu.stop()
    assert bridge.proc.returncode is not None


@pytest.mark.timeout(120)
def test_the_same_bridge_with_the_sim_driver():
    """``driver:=sim``: the same node over a simulated robot of its own: odom from its encoders,
    the link status with the sim driver, the latch service, and a non-finite cmd_vel dropped."""
    from omnifleet_ros.diagnostics import level_value
    from omnifleet_ros.ros_session import RosSession
    from omnifleet_ros.testing import Process, node_command, ros_env
    domain = unique_domain_id()
    bridge = Process(node_command('bridge', '-r', '__ns:=/robot1', '-p', 'driver:=sim',
                                  '-p', 'noise_profile:=ideal', '-p', 'initial_pose:=[1.0, 2.0, 0.5]'),
                     ros_env(domain), 'bridge')
    session = None
    try:
        bridge.wait_for_line(r'bridge: ready', 60)
        session = RosSession('sim_bridge_probe', domain)
        node = session.node
        odoms: list[Odometry] = []
        diags: list[DiagnosticStatus] = []
        latch: list[bool] = []
        node.create_subscription(Odometry, '/robot1/odom', odoms.append, 50)
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(
            s for s in m.status if s.name == 'robot1/bridge: link'), 50)
        node.create_subscription(Bool, '/robot1/latch_engaged', lambda m: latch.append(m.data), 10)
        pub = node.create_publisher(Twist, '/robot1/cmd_vel', 10)
        session.spin_while_not(lambda: odoms and diags and pub.get_subscription_count() > 0, 30,
                               'odom, diagnostics and cmd_vel of the sim bridge')
        assert (odoms[-1].pose.pose.position.x, odoms[-1].pose.pose.position.y) == pytest.approx((1.0, 2.0))
        values = {kv.key: kv.value for kv in diags[-1].values}
        assert level_value(diags[-1].level) == 0 and values['driver'] == 'sim', diags[-1]
        twist = Twist()
        twist.linear.x = 0.1                   # along its heading 0.5 rad
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            pub.publish(twist)
            session.spin_for(0.05)
        session.spin_for(0.7)                  # stopped 0.5 s after the last cmd_vel
        o = odoms[-1].pose.pose.position
        moved = math.hypot(o.x - 1.0, o.y - 2.0)
        assert 0.08 < moved < 0.2, moved
        assert math.atan2(o.y - 2.0, o.x - 1.0) == pytest.approx(0.5, abs=0.02)
        client = node.create_client(SetBool, '/robot1/latch')
        assert client.wait_for_service(timeout_sec=10)
        answer = session.spin_until(client.call_async(SetBool.Request(data=True)), 10, 'latch')
        assert answer.success, answer.message
        session.spin_while_not(lambda: latch, 5, 'latch_engaged (at 1 Hz)')
        assert latch[-1] is False                       # armed, facing nobody: the switch is open
        bad = Twist()
        bad.linear.x = math.nan
        pub.publish(bad)
        session.spin_while_not(lambda: level_value(diags[-1].level) == 1, 5, 'WARN after a NaN cmd_vel')
        assert int({kv.key: kv.value for kv in diags[-1].values}['bad_cmd_vel']) == 1
        # Re-seeds of the odometry (set_odometry): malformed ones are refused (logged, counted, WARN),
        # the bridge goes on; a good one moves the odometry to the seed (the robot stands).
        seeds = node.create_publisher(PoseWithCovarianceStamped, '/robot1/set_odometry', 10)
        session.spin_while_not(lambda: seeds.get_subscription_count() > 0, 10, 'set_odometry')
        here = odometry_to_pose(odoms[-1])
        stamp = node.get_clock().now().to_msg()
        bad = [odometry_seed('robot1/odom', Pose2D(math.nan, here.y, here.theta), stamp),
               odometry_seed('robot1/odom', Pose2D(1e308, here.y, here.theta), stamp),
               odometry_seed('robot2/odom', Pose2D(here.x + 0.05, here.y, here.theta), stamp)]
        for msg in bad:
            seeds.publish(msg)
        bridge.wait_for_line(r'robot1: refused a re-seed of its odometry \(3 so far\): frame', 10)
        session.spin_while_not(lambda: int({kv.key: kv.value for kv in diags[-1].values}['bad_seeds'])
                               == 3 and level_value(diags[-1].level) == 1, 5, 'WARN, 3 bad seeds')
        assert odometry_to_pose(odoms[-1]).distance_to(here) < 1e-6
        seed = Pose2D(here.x + 0.08, here.y - 0.04, here.theta + 0.2)
        seeds.publish(odometry_seed('robot1/odom', seed, stamp))
        session.spin_while_not(lambda: odometry_to_pose(odoms[-1]).distance_to(seed) < 1e-6, 5,
                               'the odometry at its re-seed')
        assert odometry_to_pose(odoms[-1]).theta == pytest.approx(seed.theta, abs=1e-6)
    finally:
        if session is not None:
            session.close()
        assert bridge.stop(timeout_s=10) == 0
