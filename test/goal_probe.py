"""Hostile-input probes of a launched simulated fleet: a client of every action server (goals sent
in batches, each answered or failed by a timeout, accepted ones canceled at once, rejection reasons
matched by the goal's fingerprint), HTTP posts to the dashboard, and the check that every node
process the launcher started is still alive."""
from __future__ import annotations

import http.client
import json
import os
import re
import socket
import time
from dataclasses import dataclass

from omnifleet_interfaces.action import Dock, ExecuteTask, FleetMove, NavigateWaypoints, Undock
from omnifleet_interfaces.msg import GoalRejection

from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros.qos import EVENT_DEPTH
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, omnifleet_command, ros_env

ROBOTS = ['robot1', 'robot2']


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def launch_fleet(domain: int, port: int, robots: int = 2) -> tuple[Process, dict[str, int]]:
    """The simulated fleet with its dashboard on ``port``; returns the launcher and its children's
    pids by name (``started NAME pid N``)."""
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', str(robots),
                                         '--dashboard', str(port)), ros_env(domain), 'launch')
    launcher.wait_for_line(r'\[launch\] ready: ', 150)
    pids = {m.group(1): int(m.group(2))
            for m in re.finditer(r'started (\S+) pid (\d+)', launcher.output)}
    return launcher, pids


def dead_nodes(launcher: Process, pids: dict[str, int]) -> list[str]:
    """Children that exited (the launcher said so, or their pid is gone)."""
    dead = [line for line in launcher.output.splitlines() if 'exited with code' in line]
    for name, pid in pids.items():
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            dead.append(f'{name} (pid {pid}) is gone')
    return dead


@dataclass
class Answer:
    accepted: bool
    reason: str = ''          # the published reason of a rejection
    status: int = 0           # final status of an accepted (then canceled) goal


class GoalProbe(RosSession):
    """One client per action server of the fleet; rejection reasons by goal fingerprint."""

    def __init__(self, domain_id: int, robots: list[str] = ROBOTS):
        super().__init__('test_goal_probe', domain_id, spin_period_s=0.01)
        self.types = {f'/{r}/navigate_waypoints': NavigateWaypoints for r in robots}
        self.types.update({'/fleet/move': FleetMove, '/fleet/dock': Dock, '/fleet/undock': Undock,
                           '/fleet/task': ExecuteTask})
        self.clients = {name: self.action_client(t, name, watch_rejections=False)
                        for name, t in self.types.items()}
        self.reasons: dict[tuple[str, str], str] = {}
        for name in self.types:
            self.node.create_subscription(
                GoalRejection, f'{name}/rejections',
                lambda m: self.reasons.setdefault((m.action_name, m.goal_sha256), m.reason), EVENT_DEPTH)

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        def ready():
            return all(c.server_is_ready() and self.node.count_publishers(f'{n}/rejections') > 0
                       for n, c in self.clients.items())
        self.spin_while_not(ready, timeout_s, lambda: 'action servers not ready over DDS: ' + ', '.join(
            n for n, c in self.clients.items() if not c.server_is_ready()))
        self.spin_for(0.5)

    def answer_all(self, action: str, goals: list, timeout_s: float = 20.0) -> list[Answer]:
        """Send ``goals`` to ``action`` at once; wait for every goal response (TimeoutError names
        how many went unanswered), cancel every accepted goal at once and wait for it to end; a
        rejected goal's reason is awaited on the rejections topic (AssertionError without one)."""
        client = self.clients[action]
        futures = [client.send_goal_async(g) for g in goals]
        end = time.monotonic() + timeout_s
        while not all(f.done() for f in futures):
            if time.monotonic() > end:
                missing = sum(not f.done() for f in futures)
                raise TimeoutError(f'{action}: {missing} of {len(goals)} goals unanswered after '
                                   f'{timeout_s:.0f} s')
            self.executor.spin_once(timeout_sec=self.spin_period_s)
        handles = [f.result() for f in futures]
        results = {}
        for i, h in enumerate(handles):
            if h.accepted:
                h.cancel_goal_async()
                results[i] = h.get_result_async()
        answers = []
        for i, (goal, h) in enumerate(zip(goals, handles)):
            if h.accepted:
                answers.append(Answer(True))
                continue
            key = (action, goal_fingerprint(goal))
            self.spin_while_not(lambda: key in self.reasons, 10.0,
                                f'{action}: no rejection reason published for goal {i}')
            answers.append(Answer(False, self.reasons[key]))
        for i, future in results.items():
            response = self.spin_until(future, timeout_s, f'{action}: end of a canceled goal')
            answers[i].status = response.status
        return answers

    def answer(self, action: str, goal, timeout_s: float = 20.0) -> Answer:
        return self.answer_all(action, [goal], timeout_s)[0]


def post(port: int, path: str, body: str | bytes, timeout_s: float = 20.0) -> tuple[int, dict]:
    """POST ``body`` to the dashboard; (HTTP status, the JSON answer)."""
    conn = http.client.HTTPConnection('127.0.0.1', port, timeout=timeout_s)
    try:
        conn.request('POST', path, body=body, headers={'Content-Type': 'application/json'})
        resp = conn.getresponse()
        return resp.status, json.loads(resp.read() or b'{}')
    finally:
        conn.close()


def dashboard_robots(port: int) -> list[str]:
    conn = http.client.HTTPConnection('127.0.0.1', port, timeout=5)
    try:
        conn.request('GET', '/api/state')
        state = json.loads(conn.getresponse().read())
        return [r['name'] for r in state.get('robots', []) if r.get('seen')]
    finally:
        conn.close()


def wait_for_dashboard(port: int, robots: list[str], timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while True:
        try:
            if set(robots) <= set(dashboard_robots(port)):
                return
        except OSError:
            pass
        if time.monotonic() > end:
            raise TimeoutError(f'dashboard on port {port} does not show {robots} within {timeout_s} s')
        time.sleep(0.2)
