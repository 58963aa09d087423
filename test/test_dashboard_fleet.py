"""The fleet always decides, over HTTP against real processes (issue 12, reproduction 3): the dashboard
sends a goal only through the fleet when a fleet is configured and refuses it, with the reason, while
the fleet planner is down (it never sends it to the robot around the map); without a fleet (a
``--no-fleet`` launch) it checks the goal on the map it was given and routes it along the aisles.
Judged on the simulator's ground truth (/<robot>/ground_truth)."""
from __future__ import annotations

import json
import math
import socket
import time
import urllib.error
import urllib.request

import pytest
import yaml
from nav_msgs.msg import Odometry

from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.planning import load_map
from omnifleet_core.tracking import drive_compensation_options
from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.params import drive_arguments
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, node_command, omnifleet_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(300)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def http(port: int, path: str, body: dict | None = None) -> dict:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(f'http://127.0.0.1:{port}{path}', data=data,
                                     headers={'Content-Type': 'application/json'})
    try:
        with urllib.request.urlopen(request, timeout=20) as answer:
            return json.loads(answer.read())
    except urllib.error.HTTPError as exc:          # a refused command answers 4xx with its JSON
        return json.loads(exc.read())


class Truth(RosSession):
    def __init__(self, domain_id: int, robots):
        super().__init__('test_dashboard_fleet', domain_id, spin_period_s=0.02)
        self.poses: dict = {}
        self.log: dict = {r: [] for r in robots}
        for r in robots:
            self.node.create_subscription(Odometry, f'/{r}/ground_truth',
                                          lambda m, r=r: self._on(r, m), 20)

    def _on(self, robot, msg) -> None:
        pose = odometry_to_pose(msg)
        self.poses[robot] = pose
        self.log[robot].append(pose)


def wait_seen(port: int, robots, timeout_s: float = 60.0, fleet: bool | None = None) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        state = http(port, '/api/state')
        # With a fleet: until it has heard the robots too (their modes idle, no longer unresponsive).
        seen = {r['name'] for r in state.get('robots', []) if r['seen'] and not r['stale']
                and (not fleet or r['mode'] == 'idle')}
        if set(robots) <= seen and (fleet is None or state.get('fleet') == fleet):
            return state
        assert time.monotonic() < deadline, f'dashboard state after {timeout_s} s: {state}'
        time.sleep(0.2)


def wait_goal_message(port: int, robot: str, text: str, timeout_s: float = 10.0) -> str:
    deadline = time.monotonic() + timeout_s
    while True:
        rows = {r['name']: r for r in http(port, '/api/state')['robots']}
        goal = rows.get(robot, {}).get('goal') or {}
        if text in goal.get('message', ''):
            return goal['message']
        assert time.monotonic() < deadline, f'{robot}: the page shows {goal}'
        time.sleep(0.2)


def wait_action(port: int, action: str, timeout_s: float = 30.0) -> None:
    """Until the dashboard lists ``action`` (it discovered its server's status topic)."""
    deadline = time.monotonic() + timeout_s
    while action not in [a['name'] for a in http(port, '/api/state').get('actions', [])]:
        assert time.monotonic() < deadline, f'the dashboard never saw {action}'
        time.sleep(0.2)


def test_with_a_fleet_configured_the_dashboard_refuses_while_the_fleet_planner_is_down():
    domain = unique_domain_id()
    env = ros_env(domain)
    port = free_port()
    robots = '[robot1, robot2]'
    # robot1 at (0.25, 0.25), robot2 at (0.25, 2.25) (map frame): both in column 0 of the warehouse.
    procs = [Process(node_command('mock_bridge', '-p', f'robots:={robots}',
                                  '-p', 'initial_poses:=[0.25, 0.25, 0.0, 0.25, 2.25, 0.0]'),
                     env, 'mock_bridge'),
             Process(node_command('navigate_server', '-p', f'robots:={robots}',   # the realistic plant
                                  *drive_arguments(drive_compensation_options('realistic'), 'drive_')),
                     env, 'navigate_server'),
             Process(node_command('dashboard', '-p', f'port:={port}'), env, 'dashboard')]
    truth = None
    try:
        procs[2].wait_for_line(r'dashboard: serving', 60)
        wait_seen(port, ['robot1', 'robot2'])
        truth = Truth(domain, ['robot1'])
        # The fleet planner is down: refused with the reason, the robot is not sent anywhere; again
        # once the dashboard sees robot1's own navigate server (it never goes around the fleet).
        for attempt in range(2):
            answer = http(port, '/api/goal', {'robot': 'robot1', 'x': 1.25, 'y': 0.75})
            assert not answer['ok'], answer
            assert 'the fleet planner (/fleet/move) is not available' in answer['message'], answer
            wait_action(port, '/robot1/navigate_waypoints')
        assert 'following' not in procs[1].output, procs[1].output_tail(10)
        # With the fleet planner up, the same dashboard sends through it (which checks the map:
        # that cell is a rack) and a free cell's goal is driven to.
        procs.append(Process(node_command('fleet_planner', '-p', f'robots:={robots}'), env,
                             'fleet_planner'))
        wait_seen(port, ['robot1', 'robot2'], fleet=True)
        answer = http(port, '/api/goal', {'robot': 'robot1', 'x': 1.25, 'y': 0.75})
        assert not answer['ok'] and '/fleet/move rejected' in answer['message'], answer
        shown = wait_goal_message(port, 'robot1', 'obstacle')     # the fleet's reason on the page
        assert '(1.25, 0.75) m is in cell (2, 1)' in shown, shown
        assert 'following' not in procs[1].output, procs[1].output_tail(10)   # no goal reached it
        answer = http(port, '/api/goal', {'robot': 'robot1', 'x': 0.25, 'y': 1.25})
        assert answer['ok'] and 'via /fleet/move' in answer['message'], answer
        truth.spin_while_not(lambda: 'robot1' in truth.poses and
                             math.hypot(truth.poses['robot1'].x - 0.25,
                                        truth.poses['robot1'].y - 1.25) < 0.05, 60,
                             lambda: f'robot1 at (0.25, 1.25): at {truth.poses.get("robot1")}')
    except Exception:
        for p in procs:
            print(f'{p.name} output:\n{p.output_tail(40)}')
        raise
    finally:
        if truth is not None:
            truth.close()
        for p in reversed(procs):
            p.stop()


def test_without_a_fleet_the_dashboard_checks_and_routes_a_goal_on_its_map(tmp_path):
    domain = unique_domain_id()
    port = free_port()
    scenario = tmp_path / 'one.yaml'
    scenario.write_text(yaml.safe_dump({'map': str(DEFAULT_MAP), 'cell_size_m': 0.5, 'robots': [
        {'name': 'robot1', 'start': {'x': 0.25, 'y': 0.25, 'theta': 0.0}}]}))
    launcher = Process(omnifleet_command('launch', '--sim', '--scenario', str(scenario), '--no-fleet',
                                         '--no-docking', '--dashboard', str(port)),
                       ros_env(domain), 'launch')
    truth = None
    grid = load_map(DEFAULT_MAP, cell_size_m=0.5)
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 180)
        wait_seen(port, ['robot1'], fleet=False)
        # The launcher is ready once the robot's server is; the dashboard finds servers on its own
        # discovery period: a goal it routes before that is refused as "not available".
        wait_action(port, '/robot1/navigate_waypoints')
        truth = Truth(domain, ['robot1'])
        # A rack cell: refused by name, as the fleet would.
        answer = http(port, '/api/goal', {'robot': 'robot1', 'x': 0.75, 'y': 0.75})
        assert not answer['ok'] and 'obstacle' in answer['message'], answer
        # Across a rack (the straight line from (0.25, 0.25) to (0.75, 1.25) cuts cell (1, 1)): the
        # robot goes round it along column 0 and row 2, never over a rack cell.
        answer = http(port, '/api/goal', {'robot': 'robot1', 'x': 0.75, 'y': 1.25})
        assert answer['ok'] and 'via /robot1/navigate_waypoints' in answer['message'], answer
        truth.spin_while_not(lambda: 'robot1' in truth.poses and
                             math.hypot(truth.poses['robot1'].x - 0.75,
                                        truth.poses['robot1'].y - 1.25) < 0.05, 90,
                             lambda: f'robot1 at (0.75, 1.25): at {truth.poses.get("robot1")}')
        over = [p for p in truth.log['robot1']
                if grid.blocked[grid.world_to_cell(p.x, p.y)[1], grid.world_to_cell(p.x, p.y)[0]]]
        assert not over, f'robot1 drove over rack cells: {over[:3]}'
    except Exception:
        print('launcher output:\n' + launcher.output_tail(80))
        raise
    finally:
        if truth is not None:
            truth.close()
        launcher.stop(timeout_s=10)
