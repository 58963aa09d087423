"""The QoS table (omnifleet_ros/qos.py, docs/qos.md) and the code cannot drift apart.

- Every topic a full launch creates (simulated robots with the fused localization, the fleet
  planner, task dispatcher, dock coordinator, dashboard and recorder) is in the table, and every
  endpoint of an omnifleet node on it offers (a writer) or requests (a reader) the reliability,
  durability and deadline the table gives it, read back from DDS discovery
  (get_publishers_info_by_topic / get_subscriptions_info_by_topic).
- A stream's QoS is overridden by the standard rclpy parameters
  (``qos_overrides./robot1/odom.publisher.reliability:=best_effort``): the bridge then offers what
  the parameter says, and the other streams keep the table's.
"""
from __future__ import annotations

import math
import socket
import tempfile
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from omnifleet_ros import qos
from omnifleet_ros.testing import Process, node_command, omnifleet_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(240)
INFINITE = Duration(seconds=2147483647, nanoseconds=2147483647)
# The probe's own node and rclpy's per-node topics are not the deployment's.
PROBE = 'qos_table_probe'
UNKNOWN = '_NODE_NAME_UNKNOWN_'     # an endpoint discovered before its node's name


EXPECTED = [f'/{r}/{t}' for r in ('robot1', 'robot2')
            for t in ('cmd_vel', 'odom', 'localization/pose', 'wheel_states', 'imu', 'ground_truth',
                      'fiducials', 'plan', 'robot_description', 'navigate_waypoints/rejections')] + [
    '/map', '/fleet/robot_modes', '/fleet/couplings', '/fleet/tasks', '/fleet/markers',
    '/fleet/move/rejections', '/sim/collisions', '/diagnostics', '/tf', '/tf_static']


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _reliability(policy) -> str:
    return {ReliabilityPolicy.RELIABLE: qos.RELIABLE,
            ReliabilityPolicy.BEST_EFFORT: qos.BEST_EFFORT}.get(policy, str(policy))


def _durability(policy) -> str:
    return {DurabilityPolicy.VOLATILE: qos.VOLATILE,
            DurabilityPolicy.TRANSIENT_LOCAL: qos.TRANSIENT_LOCAL}.get(policy, str(policy))


def _deadline_s(duration: Duration) -> float:
    ns = duration.nanoseconds
    return math.inf if ns == 0 or ns >= INFINITE.nanoseconds else ns / 1e9


def seen(profile) -> tuple[str, str, float]:
    """(reliability, durability, deadline [s]) of an endpoint as discovery reports it."""
    return (_reliability(profile.reliability), _durability(profile.durability),
            _deadline_s(profile.deadline))


def want(q: qos.Qos) -> tuple[str, str, float]:
    return q.reliability, q.durability, q.deadline_s


class Probe:
    def __init__(self, domain: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(PROBE, context=self.context)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def wait(self, ready, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = ready()
            if got:
                return got
            time.sleep(0.2)
        raise AssertionError(f'{what} within {timeout_s} s')


def test_every_topic_of_a_launch_is_in_the_table_with_the_qos_the_table_gives():
    domain = unique_domain_id()
    env = ros_env(domain)
    with tempfile.TemporaryDirectory() as tmp, Process(
            omnifleet_command('launch', '--sim', '--robots', '2', '--noise', 'ideal', '--no-respawn',
                              '--dashboard', str(free_port()), '--record', f'{tmp}/bag'),
            env, name='launch') as launcher:
        launcher.wait_for_line(r'\[launch\] ready', 150)
        probe = Probe(domain)
        try:
            # Discovery is complete: every topic the launch publishes is seen with its nodes' names,
            # and the dashboard (it subscribes to what it discovers) reads the plans.
            def complete():
                names = {n for n, _ in probe.node.get_topic_names_and_types()}
                if not set(EXPECTED) <= names:
                    return False
                ends = [i for n in names for i in (*probe.node.get_publishers_info_by_topic(n),
                                                  *probe.node.get_subscriptions_info_by_topic(n))]
                return all(i.node_name != UNKNOWN for i in ends) and all(
                    'dashboard' in {i.node_name for i in probe.node.get_subscriptions_info_by_topic(t)}
                    for t in ('/robot1/plan', '/robot2/plan'))
            probe.wait(complete, 60, 'every expected topic with its nodes discovered')
            # The recorder subscribes to each topic as it finds it (every 0.5 s): an endpoint made
            # after the wait above is seen before its node's name is. Check again until every
            # endpoint has its name.
            def check():
                topics = sorted(name for name, _ in probe.node.get_topic_names_and_types())
                missing, wrong, checked, unknown = [], [], 0, []
                for name in topics:
                    if name.startswith(qos.INFRASTRUCTURE):
                        continue
                    key = qos.key_of(name)
                    if key is None:
                        missing.append(name)
                        continue
                    entry = qos.TOPICS[key]
                    for info in probe.node.get_publishers_info_by_topic(name):
                        if info.node_name == UNKNOWN:
                            unknown.append(name)
                        if info.node_name in (PROBE, 'recorder', UNKNOWN):
                            continue
                        checked += 1
                        if seen(info.qos_profile) != want(entry.writer):
                            wrong.append(f'{name} published by {info.node_name}: '
                                         f'{seen(info.qos_profile)}, the table says {want(entry.writer)}')
                    for info in probe.node.get_subscriptions_info_by_topic(name):
                        if info.node_name == UNKNOWN:
                            unknown.append(name)
                        if info.node_name in (PROBE, 'recorder', UNKNOWN) or '/_action/' in name:
                            continue            # (action clients' own readers: rclpy's defaults)
                        checked += 1
                        if seen(info.qos_profile) not in {want(q) for q in entry.readers.values()}:
                            wrong.append(f'{name} read by {info.node_name}: {seen(info.qos_profile)}, '
                                         f'not one of the table\'s readers {sorted(entry.readers)}')
                # Until the nodes' endpoints are discovered, not only named: a loaded machine
                # discovers them over seconds (34 of 111 were there once at load 12).
                return None if unknown or checked <= 40 else (topics, missing, wrong, checked)
            topics, missing, wrong, checked = probe.wait(check, 30,
                                                         'every endpoint with its node\'s name')
            print(f'{len(topics)} topics, {checked} endpoints checked against the table')
            assert missing == [], f'topics the QoS table does not have: {missing}'
            assert wrong == [], '\n'.join(wrong)
            assert checked > 40, checked
            # The recorder takes every topic with the table's recording QoS (it looks for new
            # topics every 0.5 s: on a loaded machine its reader is discovered later than the rest).
            info = probe.wait(lambda: [i for i in probe.node.get_subscriptions_info_by_topic(
                '/robot1/odom') if i.node_name == 'recorder'] or None, 30,
                'the recorder\'s reader of /robot1/odom')
            assert seen(info[0].qos_profile) == want(qos.RECORD), info
        finally:
            probe.close()


def test_a_stream_s_qos_is_overridden_by_the_standard_rclpy_parameter():
    domain = unique_domain_id()
    overrides = ['-p', 'qos_overrides./robot1/odom.publisher.reliability:=best_effort',
                 '-p', 'qos_overrides./robot1/cmd_vel.subscription.reliability:=best_effort']
    with Process(node_command('mock_bridge', '-p', 'robots:=[robot1]', *overrides),
                 ros_env(domain), name='mock_bridge') as bridge:
        probe = Probe(domain)
        try:
            def endpoints():
                odom = probe.node.get_publishers_info_by_topic('/robot1/odom')
                truth = probe.node.get_publishers_info_by_topic('/robot1/ground_truth')
                cmd = probe.node.get_subscriptions_info_by_topic('/robot1/cmd_vel')
                return (odom, truth, cmd) if odom and truth and cmd else None
            odom, truth, cmd = probe.wait(endpoints, 60, f'the bridge\'s endpoints:\n'
                                                         f'{bridge.output_tail(20)}')
            assert seen(odom[0].qos_profile) == (qos.BEST_EFFORT, qos.VOLATILE, qos.STREAM_DEADLINE_S)
            assert seen(cmd[0].qos_profile)[0] == qos.BEST_EFFORT
            # Not overridden: as the table says.
            assert seen(truth[0].qos_profile) == want(qos.TOPICS['ground_truth'].writer)
            # The override is a declared, read-only parameter of the node, as rclpy makes it.
            assert bridge.proc.poll() is None, bridge.output_tail(20)
        finally:
            probe.close()


def test_the_table_refuses_a_topic_that_is_not_its_own():
    node = None
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    try:
        node = rclpy.create_node('qos_refusal', context=context)
        from nav_msgs.msg import Odometry
        with pytest.raises(ValueError, match=r"topic '/robot1/odometry' is not 'odom'"):
            qos.publisher(node, Odometry, '/robot1/odometry', 'odom')
        with pytest.raises(ValueError, match=r"topic 'odom' has no reader 'nobody'"):
            qos.profile('odom', 'nobody')
        with pytest.raises(ValueError, match=r"pose_topic: 'gps' has no QoS"):
            qos.pose_key('gps')
        assert qos.pose_key('localization/pose') == 'pose' and qos.pose_key('/robot2/odom') == 'odom'
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)


def test_docs_qos_md_holds_the_table_as_the_code_prints_it():
    page = (Path(__file__).resolve().parents[1] / 'docs' / 'qos.md').read_text()
    begin = '<!-- qos table: python3 -m omnifleet_ros.qos -->\n'
    end = '\n<!-- end of the qos table -->'
    assert begin in page and end in page, 'docs/qos.md lost its table markers'
    shown = page[page.index(begin) + len(begin):page.index(end)]
    assert shown == qos.markdown_table(), \
        'docs/qos.md differs from the table in qos.py: paste `python3 -m omnifleet_ros.qos` into it'
