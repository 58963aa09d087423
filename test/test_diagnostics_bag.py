"""Diagnostics of a launched fleet and what its bag holds, over real DDS.

`omnifleet launch --sim --robots 2 --group-size 1 --record BAG --dashboard PORT`: one bridge per
robot (so one robot's can be killed alone), fused localization, navigate servers, fleet planner,
dock coordinator, recorder, dashboard. Every node of it publishes on /diagnostics within 2 s; when
robot2's bridge is killed (SIGKILL, by pid) a status about robot2 says ERROR within 2 s and the
dashboard shows robot2 at ERROR (robot1 not). The bag, read back with rosbags, holds /tf,
/tf_static, both robot descriptions and /diagnostics, and `omnifleet replay` republishes it on
another domain (the latched /tf_static and descriptions reach a late subscriber; /tf flows).
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(400)
ROBOTS = ('robot1', 'robot2')
NODES = ('/mock_bridge_0', '/mock_bridge_1', '/localization_0', '/localization_1',
         '/navigate_server_0', '/navigate_server_1', '/fleet_planner', '/dock_coordinator')
ERROR = 2
LATCHED = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _level(status) -> int:
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def _launch_options() -> list[str]:
    """--no-respawn where the launcher respawns dead nodes (a killed bridge must stay dead)."""
    text = subprocess.run(omnifleet_command('launch', '--help'), capture_output=True, text=True,
                          timeout=60).stdout
    return ['--no-respawn'] if '--no-respawn' in text else []


def _dashboard_state(port: int) -> dict:
    with urllib.request.urlopen(f'http://127.0.0.1:{port}/api/state', timeout=2) as r:
        return json.loads(r.read())


@pytest.fixture(scope='module')
def run():
    domain = unique_domain_id()
    env = ros_env(domain)
    work = Path(tempfile.mkdtemp(prefix='omnifleet-diag-'))
    bag = work / 'bag'
    port = _free_port()
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '2', '--group-size', '1',
                                         '--record', str(bag), '--dashboard', str(port),
                                         *_launch_options()), env, 'launch')
    session = None
    result = {'bag': bag, 'domain': domain, 'env': env}
    try:
        launcher.wait_for_line(r'\[launch\] ready', 180)
        pid = int(launcher.wait_for_line(r'started mock_bridge\[robot2\] pid (\d+)', 1).group(1))
        session = RosSession('diagnostics_probe', domain, spin_period_s=0.01)
        seen: list[tuple[float, object]] = []
        session.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: seen.extend((time.monotonic(), s) for s in m.status), 200)
        # Once every node's /diagnostics publisher is discovered, each must be heard within 2 s.
        session.spin_while_not(lambda: session.node.count_publishers('/diagnostics') >= len(NODES),
                               60, lambda: f'{len(NODES)} /diagnostics publishers (found '
                                           f'{session.node.count_publishers("/diagnostics")})')
        seen.clear()
        first = time.monotonic()

        def nodes_heard() -> set:
            return {kv.value for _, s in seen for kv in s.values if kv.key == 'node'}
        session.spin_while_not(lambda: set(NODES) <= nodes_heard() or time.monotonic() > first + 2.0,
                               10, 'two seconds of /diagnostics')
        result['nodes'] = nodes_heard()
        result['robots_before'] = {s.hardware_id for _, s in seen}
        # Kill robot2's bridge; wait for a status of robot2 at ERROR.
        seen.clear()
        os.killpg(pid, signal.SIGKILL)
        t_kill = time.monotonic()

        def robot2_error():
            return next(((t, s) for t, s in seen if s.hardware_id == 'robot2' and _level(s) >= ERROR),
                        None)
        session.spin_while_not(lambda: robot2_error() is not None, 10,
                               lambda: 'robot2 at ERROR on /diagnostics')
        t_error, status = robot2_error()
        result['error_after_s'] = t_error - t_kill
        result['error_status'] = f'{status.name}: {status.message}'
        # The dashboard's view (it refreshes at 10 Hz).
        state = None
        end = t_kill + 10
        while time.monotonic() < end:
            session.spin_for(0.1)
            state = _dashboard_state(port)
            health = {r['name']: (r.get('diagnostics') or {}).get('level') for r in state['robots']}
            if health.get('robot2') == 'ERROR':
                result['dashboard_after_s'] = time.monotonic() - t_kill
                break
        result['dashboard'] = state
        # robot1 is not robot2's bridge: its health is its own. On a loaded machine its own pose can
        # go stale for a moment too (robot1 ERROR with robot2 in a fresh-clone suite at load 20), so
        # it is judged over the next 5 s: at OK or WARN at some time while robot2 stays at ERROR.
        result['robot1_levels'] = []
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            health = {r['name']: (r.get('diagnostics') or {}).get('level')
                      for r in _dashboard_state(port)['robots']}
            result['robot1_levels'].append((health.get('robot1'), health.get('robot2')))
            if health.get('robot1') in ('OK', 'WARN') and health.get('robot2') == 'ERROR':
                break
            session.spin_for(0.1)
        session.close()
        session = None
        launcher.proc.send_signal(signal.SIGINT)      # the recorder closes the bag
        launcher.wait(60)
        result['launch_log'] = launcher.output_tail(60)
        yield result
    finally:
        if session is not None:
            session.close()
        launcher.stop(timeout_s=10)


def test_every_node_publishes_diagnostics_within_2_s(run):
    missing = set(NODES) - run['nodes']
    assert not missing, f'no diagnostics within 2 s from {sorted(missing)}; heard {sorted(run["nodes"])}'
    assert {'robot1', 'robot2'} <= run['robots_before']


def test_killing_a_bridge_turns_its_robot_to_error_within_2_s(run):
    print(f'kill -> ERROR on /diagnostics {run["error_after_s"]:.2f} s ({run["error_status"]}); '
          f'on the dashboard {run.get("dashboard_after_s", float("nan")):.2f} s')
    assert run['error_after_s'] < 2.0, (run['error_after_s'], run['error_status'])
    assert 'dashboard_after_s' in run, f'dashboard never showed robot2 at ERROR: {run["dashboard"]}'
    assert run['dashboard_after_s'] < 2.0, run['dashboard_after_s']
    assert run['robot1_levels'][-1][0] in ('OK', 'WARN') and run['robot1_levels'][-1][1] == 'ERROR', (
        f'(robot1, robot2) levels on the dashboard over 5 s: {run["robot1_levels"]}')


def test_the_bag_holds_tf_descriptions_and_diagnostics(run):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    wanted = ['/tf', '/tf_static', '/robot1/robot_description', '/robot2/robot_description',
              '/diagnostics']
    with AnyReader([run['bag']], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for topic in wanted:
            assert counts.get(topic, 0) > 0, f'{topic} not in the bag ({sorted(counts)})'
        frames, urdf = set(), {}
        for connection, _, raw in reader.messages(
                connections=[c for c in reader.connections if c.topic in wanted[:4]]):
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == 'tf2_msgs/msg/TFMessage':
                frames |= {(t.header.frame_id, t.child_frame_id) for t in msg.transforms}
            else:
                urdf[connection.topic] = msg.data
    for r in ROBOTS:
        assert ('map', f'{r}/odom') in frames and (f'{r}/odom', f'{r}/base_link') in frames
        assert (f'{r}/base_link', f'{r}/gyro_link') in frames
        assert f'<joint name="{r}/wheel1" type="continuous">' in urdf[f'/{r}/robot_description']


def test_the_foxglove_layout_names_topics_of_the_bag(run):
    """Every topic of robot1, robot2 and the fleet that the layout draws is one the bag has."""
    from rosbags.highlevel import AnyReader
    layout = json.loads((Path(__file__).resolve().parents[1] / 'docs' / 'foxglove'
                         / 'omnifleet-layout.json').read_text())
    panels = layout['configById']
    named = set(panels['3D!omnifleet_map']['topics'])
    named |= {p['value'].split('.')[0] for p in panels['Plot!omnifleet_wheels']['paths']}
    named |= {panels['DiagnosticSummary!omnifleet']['topicToRender'],
              panels['RawMessages!omnifleet_couplings']['topicPath']}
    with AnyReader([run['bag']]) as reader:
        topics = {c.topic for c in reader.connections}
    ours = {t for t in named if not t.startswith(('/robot3/', '/robot4/'))}
    assert ours - topics == set(), f'the layout names topics the bag lacks: {sorted(ours - topics)}'
    assert {'/map', '/robot1/robot_description', '/robot1/wheel_states', '/diagnostics'} <= ours


def test_replay_republishes_the_bag_on_another_domain(run):
    domain = unique_domain_id()
    env = ros_env(domain)
    topics = ['/tf', '/tf_static', '/robot1/robot_description']
    with Process(omnifleet_command('replay', str(run['bag']), '--domain', str(domain),
                                   '--topics', *topics), env, 'replay') as replay:
        replay.wait_for_line(r'replay: playing \d+ messages on 3 topics', 60)
        session = RosSession('replay_probe', domain, spin_period_s=0.01)
        try:
            got = {'tf': 0, 'static': [], 'urdf': []}
            session.node.create_subscription(
                TFMessage, '/tf', lambda m: got.__setitem__('tf', got['tf'] + 1), 100)
            session.node.create_subscription(TFMessage, '/tf_static', got['static'].append, LATCHED)
            session.node.create_subscription(String, '/robot1/robot_description',
                                             got['urdf'].append, LATCHED)
            session.spin_while_not(lambda: got['tf'] >= 20 and got['static'] and got['urdf'], 60,
                                   lambda: f'replayed messages (got {got["tf"]} /tf, '
                                           f'{len(got["static"])} /tf_static, '
                                           f'{len(got["urdf"])} descriptions)')
        finally:
            session.close()
