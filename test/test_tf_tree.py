"""The TF tree of REP 105 and the robot descriptions, over real DDS: a two-robot simulated fleet
(one mock_bridge and one localization hosting both, realistic noise; robot2's odometry starts 6 cm
and 3 deg off its true pose, so its map -> odom is far from the identity) driven in circles by the test.

From /tf and /tf_static alone (a small transform walk of our own; no tf2 library here), the chain
map -> robotN/odom -> robotN/base_link equals the fused pose (localization/pose) of the same stamp
within 1 mm, and odom -> base_link equals the bridge's odometry; the sensor links hang from base_link.
Each published URDF (transient local /robotN/robot_description) has its wheels where
omnifleet_core.robot puts them, with its radius.
"""
from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, node_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(300)
ROBOTS = ('robot1', 'robot2')
STARTS = (0.75, 0.25, 0.0, 1.75, 0.25, math.pi / 2)
ODOM_ERRORS = (0.0, 0.0, 0.0, 0.06, -0.04, 0.05)
LATCHED = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _matrix(tr) -> np.ndarray:
    """4x4 homogeneous matrix of a geometry_msgs/Transform."""
    x, y, z, w = tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = [tr.translation.x, tr.translation.y, tr.translation.z]
    return m


class TfBuffer:
    """Every transform received, by child frame: (stamp [ns], parent, 4x4 matrix), and the static
    ones (one per child). ``lookup`` walks from a frame up to the target, taking each dynamic edge
    at the sample nearest the time (it must be within ``tolerance_ns``)."""

    def __init__(self):
        self.dynamic: dict[str, list[tuple[int, str, np.ndarray]]] = {}
        self.static: dict[str, tuple[str, np.ndarray]] = {}

    def on_tf(self, msg: TFMessage) -> None:
        for t in msg.transforms:
            self.dynamic.setdefault(t.child_frame_id, []).append(
                (_ns(t.header.stamp), t.header.frame_id, _matrix(t.transform)))

    def on_static(self, msg: TFMessage) -> None:
        for t in msg.transforms:
            self.static[t.child_frame_id] = (t.header.frame_id, _matrix(t.transform))

    def edge(self, child: str, t_ns: int, tolerance_ns: int) -> tuple[str, np.ndarray]:
        if child in self.static:
            return self.static[child]
        samples = self.dynamic.get(child)
        if not samples:
            raise LookupError(f'no transform to {child}')
        best = min(samples, key=lambda s: abs(s[0] - t_ns))
        if abs(best[0] - t_ns) > tolerance_ns:
            raise LookupError(f'{child}: nearest sample {abs(best[0] - t_ns) / 1e6:.1f} ms away')
        return best[1], best[2]

    def lookup(self, target: str, source: str, t_ns: int, tolerance_ns: int = 1_000_000):
        """The pose of ``source`` in ``target`` at ``t_ns`` (4x4)."""
        m, frame = np.eye(4), source
        for _ in range(20):
            if frame == target:
                return m
            parent, edge = self.edge(frame, t_ns, tolerance_ns)
            m, frame = edge @ m, parent
        raise LookupError(f'{source} does not lead to {target}')


def _planar(m: np.ndarray) -> tuple[float, float, float]:
    return float(m[0, 3]), float(m[1, 3]), math.atan2(m[1, 0], m[0, 0])


def _pose(msg: Odometry) -> tuple[float, float, float]:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return p.x, p.y, 2 * math.atan2(q.z, q.w)


def _angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(scope='module')
def fleet():
    domain = unique_domain_id()
    env = ros_env(domain)
    names = '[' + ', '.join(ROBOTS) + ']'
    poses = '[' + ', '.join(str(float(v)) for v in STARTS) + ']'
    errors = '[' + ', '.join(str(float(v)) for v in ODOM_ERRORS) + ']'
    bridge = Process(node_command('mock_bridge', '-p', f'robots:={names}', '-p',
                                  f'initial_poses:={poses}', '-p', f'initial_odom_errors:={errors}',
                                  '-p', 'noise_profile:=realistic'), env, 'mock_bridge')
    loc = Process(node_command('localization_node', '-p', f'robots:={names}', '-p',
                               f'initial_poses:={poses}'), env, 'localization')
    session = None
    try:
        bridge.wait_for_line(r'mock_bridge: ready', 90)
        loc.wait_for_line(r'localization: ready', 90)
        session = RosSession('tf_probe', domain, spin_period_s=0.01)
        node = session.node
        buf = TfBuffer()
        odom = {r: {} for r in ROBOTS}
        fused = {r: {} for r in ROBOTS}
        urdf: dict[str, str] = {}
        node.create_subscription(TFMessage, '/tf', buf.on_tf, QoSProfile(depth=500))
        node.create_subscription(TFMessage, '/tf_static', buf.on_static, LATCHED)
        cmd = {}
        for r in ROBOTS:
            node.create_subscription(Odometry, f'/{r}/odom',
                                     lambda m, r=r: odom[r].__setitem__(_ns(m.header.stamp), _pose(m)), 200)
            node.create_subscription(Odometry, f'/{r}/localization/pose',
                                     lambda m, r=r: fused[r].__setitem__(_ns(m.header.stamp), _pose(m)), 200)
            node.create_subscription(String, f'/{r}/robot_description',
                                     lambda m, r=r: urdf.__setitem__(r, m.data), LATCHED)
            cmd[r] = node.create_publisher(Twist, f'/{r}/cmd_vel', 10)
        session.spin_while_not(lambda: all(fused[r] for r in ROBOTS) and len(urdf) == 2
                               and buf.static, 60, 'fused poses, descriptions and /tf_static')
        twist = Twist()
        # every wheel well above the drive's dead zone (wheel 1: 7.6 rad/s, wheels 2 and 3: 2.4)
        twist.linear.x, twist.linear.y, twist.angular.z = 0.1, 0.0, 1.2

        def corrections_seen(r: str) -> int:
            if not fused[r] or f'{r}/base_link' not in buf.dynamic:
                return 0
            since = max(min(fused[r]), buf.dynamic[f'{r}/base_link'][0][0])
            return sum(1 for t, _, _ in buf.dynamic.get(f'{r}/odom', [])
                       if since <= t <= max(fused[r]))
        # Drive until 30 map -> odom of each robot are in the window the test sees whole (at least
        # 3 s; a loaded machine delivers slowly), at most 30 s.
        start = time.monotonic()
        while time.monotonic() - start < 30:
            for r in ROBOTS:
                cmd[r].publish(twist)
            session.spin_for(0.05)
            if time.monotonic() - start > 3 and all(corrections_seen(r) >= 30 for r in ROBOTS):
                break
        for r in ROBOTS:
            cmd[r].publish(Twist())
        session.spin_for(0.5)
        yield {'buf': buf, 'odom': odom, 'fused': fused, 'urdf': urdf,
               'log': lambda: bridge.output_tail(20) + '\n' + loc.output_tail(20)}
    finally:
        if session is not None:
            session.close()
        loc.stop()
        bridge.stop()


@pytest.mark.parametrize('robot', ROBOTS)
def test_map_to_base_link_through_tf_is_the_fused_pose(fleet, robot):
    buf, fused = fleet['buf'], fleet['fused'][robot]
    corrections = buf.dynamic.get(f'{robot}/odom', [])
    assert corrections, f'no map -> {robot}/odom on /tf:\n' + fleet['log']()
    assert all(parent == 'map' for _, parent, _ in corrections)
    checked, moved = 0, []
    # From the first fused pose and the bridge's first odom -> base_link on (each publisher meets
    # the test's subscriptions on its own; the bridge builds /tf only once it sees a subscriber).
    # Up to the last fused pose taken (the test's own queue may still hold the newest).
    since = max(min(fused), min(t for t, _, _ in buf.dynamic[f'{robot}/base_link']))
    for t_ns, _, _ in corrections:
        if not since <= t_ns <= max(fused):
            continue
        # The fused pose of that stamp (within 1 ms).
        near = min(fused, key=lambda s: abs(s - t_ns))
        assert abs(near - t_ns) <= 1_000_000, f'no fused pose within 1 ms of a map -> odom stamp'
        x, y, th = _planar(buf.lookup('map', f'{robot}/base_link', t_ns))
        fx, fy, fth = fused[near]
        assert math.hypot(x - fx, y - fy) <= 1e-3, (robot, t_ns, (x, y), (fx, fy))
        assert abs(_angle(th - fth)) <= 1e-3
        checked += 1
        moved.append((fx, fy))
    assert checked >= 30, f'only {checked} map -> odom transforms'
    path = sum(math.dist(a, b) for a, b in zip(moved, moved[1:]))
    assert path > 0.1, f'{robot} moved only {path:.3f} m: the check proved little'
    if robot == 'robot2':      # its odometry started off: the correction is not the identity
        _, _, m = corrections[-1]
        assert math.hypot(m[0, 3], m[1, 3]) > 0.03


@pytest.mark.parametrize('robot', ROBOTS)
def test_odom_to_base_link_is_the_odometry(fleet, robot):
    buf, odom = fleet['buf'], fleet['odom'][robot]
    samples = buf.dynamic.get(f'{robot}/base_link', [])
    assert len(samples) >= 30, f'{len(samples)} odom -> base_link transforms'
    assert all(parent == f'{robot}/odom' for _, parent, _ in samples)
    matched = 0
    for t_ns, _, m in samples:
        if t_ns in odom:                       # the same stamp as an odometry message
            x, y, th = _planar(m)
            ox, oy, oth = odom[t_ns]
            assert math.hypot(x - ox, y - oy) <= 1e-6 and abs(_angle(th - oth)) <= 1e-6
            matched += 1
    assert matched >= 0.8 * len(samples), f'{matched} of {len(samples)} stamps match an odometry'
    # Wheel joints move with the wheels; sensors hang from base_link.
    for w in ('wheel1', 'wheel2', 'wheel3'):
        wheel = buf.dynamic[f'{robot}/{w}_link']
        assert wheel[0][1] == f'{robot}/base_link'
        assert not np.allclose(wheel[0][2][:3, :3], wheel[-1][2][:3, :3]), f'{w} did not turn'
    for link in ('gyro_link', 'floor_camera_link', 'dock_beacon_link', 'latch_front_link'):
        assert buf.static[f'{robot}/{link}'][0] == f'{robot}/base_link'


@pytest.mark.parametrize('robot', ROBOTS)
def test_published_urdf_has_the_robots_wheels(fleet, robot):
    root = ET.fromstring(fleet['urdf'][robot])
    links = {link.get('name'): link for link in root.findall('link')}
    joints = {j.get('name'): j for j in root.findall('joint')}
    p = DEFAULT_ROBOT
    angles = []
    for w in ('wheel1', 'wheel2', 'wheel3'):
        joint = joints[f'{robot}/{w}']      # the joint names of wheel_states
        assert joint.get('type') == 'continuous'
        x, y, z = (float(v) for v in joint.find('origin').get('xyz').split())
        assert math.hypot(x, y) == pytest.approx(p.wheel_base_m, abs=1e-6)
        assert z == pytest.approx(p.wheel_radius_m, abs=1e-6)
        angles.append(math.degrees(math.atan2(y, x)) % 360)
        child = links[joint.find('child').get('link')]
        radius = float(child.find('visual/geometry/cylinder').get('radius'))
        assert radius == pytest.approx(p.wheel_radius_m, abs=1e-9)
    # Wheel 1 drives along +x (eq. 5.2), so it sits on -y; the others 120 degrees on.
    assert sorted(angles) == pytest.approx([30, 150, 270], abs=1e-4)
    assert joints[f'{robot}/wheel1'].find('origin').get('xyz').split()[1].startswith('-')
