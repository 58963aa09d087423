"""Transport tasks over real DDS (/fleet/task, the task_dispatcher the launcher starts beside the fleet
planner): two ideal robots on odometry poses, one process per robot (so one robot's nodes can be
killed), nothing restarted. Delivery is judged on ground truth (/robotN/ground_truth): the robot stood
on the pick-up cell's centre, and later on the drop-off's. robot1 starts on cell (0, 0), robot2 on
(1, 0) of the default warehouse map (rows 1, 3, ... are racks, free columns 0, 5, 10, ...)."""
from __future__ import annotations

import bisect
import math
import os
import re
import signal
import time

import pytest
import yaml
from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import ExecuteTask
from omnifleet_interfaces.msg import TaskQueue, Waypoint
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from rclpy.action import ActionClient

from omnifleet_ros.qos import ACTION_QOS
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.task_dispatcher import FEEDBACK_QOS
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id
from supervision_helpers import current_pid

pytestmark = pytest.mark.timeout(400)
NAMES = ['robot1', 'robot2']
AT_M = 0.05          # on a cell: within this of its centre (ground truth)


def cell(c: int, r: int) -> tuple[float, float]:
    return ((c + 0.5) * 0.5, (r + 0.5) * 0.5)


class TaskClient(RosSession):
    def __init__(self, domain: int, node_name: str = 'test_task_client'):
        super().__init__(node_name, domain, spin_period_s=0.02)
        # Every feedback of a burst of 100 tasks (the server's depth, omnifleet_ros.task_dispatcher).
        self.client = ActionClient(self.node, ExecuteTask, '/fleet/task',
                                   feedback_sub_qos_profile=FEEDBACK_QOS, **ACTION_QOS)
        self._action_clients.append(self.client)
        self.watch_rejections('/fleet/task')
        self.tracks: dict[str, list] = {n: [] for n in NAMES}
        self.queue: TaskQueue | None = None
        self.feedback: dict[bytes, list] = {}
        for name in NAMES:
            self.node.create_subscription(Odometry, f'/{name}/ground_truth',
                                          lambda m, n=name: self._on_truth(n, m), 50)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(TaskQueue, '/fleet/tasks', self._on_queue, latched)

    def _on_truth(self, name, msg):
        p = msg.pose.pose.position
        self.tracks[name].append((time.monotonic(), p.x, p.y))

    def _on_queue(self, msg):
        self.queue = msg

    def here(self, name):
        return self.tracks[name][-1][1:]

    @staticmethod
    def goal(pick, drop, **fields) -> ExecuteTask.Goal:
        g = ExecuteTask.Goal(pickup=Waypoint(x=pick[0], y=pick[1], theta=0.0),
                             dropoff=Waypoint(x=drop[0], y=drop[1], theta=0.0))
        for k, v in fields.items():
            setattr(g, k, v)
        return g

    def send_async(self, goal):
        return self.client.send_goal_async(goal, feedback_callback=self._on_feedback)

    def _on_feedback(self, msg):
        self.feedback.setdefault(bytes(msg.goal_id.uuid), []).append(msg.feedback)

    def send(self, goal, timeout_s=20.0):
        return self.goal_response(self.send_async(goal), timeout_s, 'task goal response')

    def states(self, handle) -> list[str]:
        return [f.state for f in self.feedback.get(bytes(handle.goal_id.uuid), [])]

    def wait_state(self, handle, state, timeout_s):
        self.spin_while_not(lambda: state in self.states(handle), timeout_s,
                            lambda: f'no {state} feedback: {self.states(handle)}')
        return [f for f in self.feedback[bytes(handle.goal_id.uuid)] if f.state == state][0]

    def result(self, handle, timeout_s):
        return self.goal_result(handle, timeout_s, 'task result')


def visited_in_order(track, points, since=0.0, tol=AT_M):
    """Whether the ground-truth track stood within ``tol`` of each point in turn (after ``since``)."""
    i = 0
    for t, x, y in track:
        if t < since:
            continue
        if math.hypot(x - points[i][0], y - points[i][1]) < tol:
            i += 1
            if i == len(points):
                return True
    return False


def moved_since(client, name, start, distance_m):
    x, y = client.here(name)
    return math.hypot(x - start[0], y - start[1]) > distance_m


def wait_still(client, names, window_s=1.0, tol_m=0.003, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while True:
        before = {n: client.here(n) for n in names}
        client.spin_for(window_s)
        if all(math.hypot(client.here(n)[0] - before[n][0], client.here(n)[1] - before[n][1]) < tol_m
               for n in names):
            return
        assert time.monotonic() < deadline, 'the robots did not come to rest'


@pytest.fixture(scope='module')
def fleet():
    domain = unique_domain_id()
    # No dock coordinator: none of these tasks needs a docked pair (test_pair_task_dds has those).
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '2', '--noise', 'ideal',
                                         '--localization', 'odom', '--group-size', '1',
                                         '--no-respawn', '--no-docking'), ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 150)
        client = TaskClient(domain)
        client.spin_while_not(lambda: client.client.server_is_ready() and client.queue is not None
                              and all(client.tracks[n] for n in NAMES)
                              and client.node.count_publishers('/fleet/task/rejections') > 0, 60,
                              'the task dispatcher is not ready over DDS')
        client.spin_for(1.0)
        yield client, launcher, domain
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(120))


@pytest.mark.parametrize('fields, reason', [
    (dict(pickup=(100.0, 0.25)), r'^pickup: \(100, 0.25\) m is outside the map'),
    (dict(dropoff=(math.nan, 0.25)), r'^dropoff.x: not a finite number \(nan\)'),
    (dict(pickup=cell(2, 1)), r'^pickup: .* obstacle'),
    (dict(dropoff=cell(3, 0)), r'^dropoff: cell \(3, 0\) is the pick-up cell'),
    (dict(priority=1000), r'^priority: 1000 is outside 0..100'),
    (dict(earliest_start_s=math.inf), r'^earliest_start_s: not a finite number'),
])
def test_a_bad_task_is_rejected_with_the_field_and_the_reason(fleet, fields, reason):
    client, _, _ = fleet
    pick, drop = fields.pop('pickup', cell(3, 0)), fields.pop('dropoff', cell(6, 2))
    goal = client.goal(pick, drop, **fields)
    handle = client.send(goal)
    assert not handle.accepted
    assert re.search(reason, client.rejection_reason(goal, 5.0)), client.rejection_reason(goal)


def test_a_task_sent_with_send_goal_is_delivered_on_ground_truth(fleet):
    client, _, domain = fleet
    pick, drop = cell(4, 0), cell(6, 2)
    since = time.monotonic()
    goal = (f'{{pickup: {{x: {pick[0]}, y: {pick[1]}, theta: 0.0}}, dropoff: {{x: {drop[0]}, '
            f'y: {drop[1]}, theta: 0.0}}, name: first}}')
    with Process(omnifleet_command('send-goal', '/fleet/task', 'omnifleet_interfaces/action/ExecuteTask',
                                   goal, '--feedback'), ros_env(domain), 'send-goal') as sender:
        deadline = time.monotonic() + 120
        while sender.proc.poll() is None:
            client.spin_for(0.1)        # the ground-truth tracks go on
            assert time.monotonic() < deadline, sender.output_tail()
        code = sender.wait(5)
        out = sender.output
    assert code == 0, out
    for state in ('to_pickup', 'loaded', 'to_dropoff'):
        assert f'state: {state}' in out, out
    result = yaml.safe_load(out.split('Result:\n', 1)[1].split('Goal finished', 1)[0])
    assert result['state'] == 'delivered' and result['error_code'] == 0, result
    robot = result['robots'][0]
    assert robot == 'robot2', result        # the nearer of the two free robots
    assert 0 <= result['assigned_after_s'] <= result['loaded_after_s'] <= result['ended_after_s']
    client.spin_for(0.3)
    assert visited_in_order(client.tracks[robot], [pick, drop], since), client.tracks[robot][-1]


def test_cancel_a_queued_task_and_an_active_one(fleet):
    client, _, _ = fleet
    wait_still(client, NAMES)
    # Queued: it may not start for an hour.
    later = client.send(client.goal(cell(8, 0), cell(9, 2), earliest_start_s=3600.0, name='later'))
    assert later.accepted
    client.wait_state(later, 'queued', 10)
    client.spin_until(later.cancel_goal_async(), 10, 'cancel of the queued task')
    r = client.result(later, 10)
    assert r.status == GoalStatus.STATUS_CANCELED and r.result.state == 'canceled', r.result
    assert r.result.robots == [] and r.result.assigned_after_s == -1.0, r.result
    # Active: far away; canceled once its robot is on its way (ground truth), it stops there.
    pick = cell(14, 2)
    active = client.send(client.goal(pick, cell(15, 4), name='far'))
    assert active.accepted
    fb = client.wait_state(active, 'to_pickup', 30)
    robot = fb.robots[0]
    start = client.here(robot)
    client.spin_while_not(lambda: moved_since(client, robot, start, 0.15), 30,
                          f'{robot} did not set off')
    client.spin_until(active.cancel_goal_async(), 10, 'cancel of the active task')
    r = client.result(active, 30)
    assert r.status == GoalStatus.STATUS_CANCELED and r.result.state == 'canceled', r.result
    assert r.result.robots == [robot], r.result
    wait_still(client, [robot], timeout_s=10)
    x, y = client.here(robot)
    assert math.hypot(x - pick[0], y - pick[1]) > 1.0, (robot, x, y)   # stopped well short of it
    queue = client.queue
    states = {t.name: t.state for t in queue.tasks}
    assert states.get('later') == 'canceled' and states.get('far') == 'canceled', states


def test_100_tasks_within_a_second_are_all_accepted_and_queued_in_order(fleet):
    client, _, _ = fleet
    canceled_before = client.queue.canceled
    # They may start in an hour: all stay queued (same priority: served in acceptance order).
    goals = [client.goal(cell(2 + i % 20, 0), cell(2 + i % 20, 2), earliest_start_s=3600.0,
                         name=f'flood-{i:03d}') for i in range(100)]
    t0 = time.monotonic()
    futures = [client.send_async(g) for g in goals]
    sent_s = time.monotonic() - t0
    assert sent_s < 1.0, sent_s
    client.spin_while_not(lambda: all(f.done() for f in futures), 60,
                          lambda: f'{sum(f.done() for f in futures)} of 100 answered')
    handles = [f.result() for f in futures]
    assert all(h.accepted for h in handles), [g.name for g, h in zip(goals, handles) if not h.accepted]
    names = [f'flood-{i:03d}' for i in range(100)]

    def queued():
        q = client.queue
        return [t.name for t in q.tasks if t.name.startswith('flood-') and t.state == 'queued']
    client.spin_while_not(lambda: len(queued()) == 100, 20, lambda: f'{len(queued())} queued')
    assert queued() == names
    positions = {}
    client.spin_while_not(lambda: all(bytes(h.goal_id.uuid) in client.feedback for h in handles), 20,
                          'feedback of every task')
    for name, h in zip(names, handles):
        positions[name] = client.feedback[bytes(h.goal_id.uuid)][-1].queue_position
    assert [positions[n] for n in names] == list(range(100)), positions
    # None lost: each one answers its cancel and ends canceled.
    for h in handles:
        h.cancel_goal_async()
    results = [h.get_result_async() for h in handles]
    client.spin_while_not(lambda: all(f.done() for f in results), 60,
                          lambda: f'{sum(f.done() for f in results)} of 100 ended')
    assert all(f.result().result.state == 'canceled' for f in results)
    client.spin_while_not(lambda: client.queue.canceled == canceled_before + 100, 10,
                          lambda: f'{client.queue.canceled - canceled_before} counted canceled')
    assert not [t for t in client.queue.tasks if t.state not in ('delivered', 'failed', 'canceled')]


def both_moving_s(tracks, since, speed_mps=0.05, window_s=0.5, step_s=0.1) -> float:
    """How long both robots moved at once [s]: the time (sampled every ``step_s``) at which each one's
    ground truth moved faster than ``speed_mps`` over the last ``window_s``."""
    def position(track, times, t):
        i = max(0, bisect.bisect_right(times, t) - 1)
        return track[i][1:]

    tracks = [[p for p in tracks[n] if p[0] >= since] for n in NAMES]
    times = [[p[0] for p in tr] for tr in tracks]
    t, end, both = since + window_s, min(tm[-1] for tm in times), 0
    while t <= end:
        moving = []
        for tr, tm in zip(tracks, times):
            (x0, y0), (x1, y1) = position(tr, tm, t - window_s), position(tr, tm, t)
            moving.append(math.hypot(x1 - x0, y1 - y0) > speed_mps * window_s)
        both += all(moving)
        t += step_s
    return both * step_s


def test_the_queue_drains_with_both_robots_moving_at_once(fleet):
    client, _, _ = fleet
    wait_still(client, NAMES)
    since = time.monotonic()
    cells = [((1, 0), (2, 0)), ((8, 2), (9, 2)), ((3, 0), (4, 0)), ((10, 2), (11, 2))]
    handles = [client.send(client.goal(cell(*p), cell(*d), name=f'drain-{i}'))
               for i, (p, d) in enumerate(cells)]
    assert all(h.accepted for h in handles)
    futures = [h.get_result_async() for h in handles]
    client.spin_while_not(lambda: all(f.done() for f in futures), 120,
                          lambda: f'{sum(f.done() for f in futures)} of {len(cells)} delivered')
    results = [f.result().result for f in futures]
    assert [r.state for r in results] == ['delivered'] * len(cells), results
    assert {r.robots[0] for r in results} == set(NAMES), results      # both robots served
    for (p, d), r in zip(cells, results):
        assert visited_in_order(client.tracks[r.robots[0]], [cell(*p), cell(*d)], since), r
    # The tasks ran on both robots at once (FleetMoves for idle robots while another moves): for
    # seconds, not only as one FleetMove ends and the next begins.
    overlap = both_moving_s(client.tracks, since)
    print(f"both moving for {overlap:.1f} s")
    assert overlap >= 3.0, overlap
    client.spin_while_not(lambda: not [t for t in client.queue.tasks if t.state not in
                                       ('delivered', 'failed', 'canceled')], 10, 'open tasks left')


def test_a_robot_killed_mid_task_loses_it_and_another_robot_delivers_it(fleet):
    client, launcher, _ = fleet
    wait_still(client, NAMES)
    # The nearer robot takes it; the other reaches the pick-up through column 0 or column 5, whichever
    # the killed robot does not stand in.
    here = {n: client.here(n) for n in NAMES}
    pick, drop = cell(4, 2), cell(2, 2)
    # Both crawl (a tenth of their wheel speed) until the kill, so that the robot that takes the task
    # is killed on its way however busy the machine is: it cannot reach the pick-up first.
    for i in range(len(NAMES)):
        client.set_speed_scales(f'mock_bridge_{i}', [0.1])
    since = time.monotonic()
    handle = client.send(client.goal(pick, drop, name='orphan'))
    assert handle.accepted
    fb = client.wait_state(handle, 'to_pickup', 30)
    victim = fb.robots[0]
    other = [n for n in NAMES if n != victim][0]
    client.spin_while_not(lambda: moved_since(client, victim, here[victim], 0.03), 30,
                          f'{victim} did not set off')
    for node in (f'mock_bridge[{victim}]', f'navigate_server[{victim}]'):
        os.kill(current_pid(launcher, node), signal.SIGKILL)
    killed = time.monotonic()
    client.set_speed_scales(f'mock_bridge_{NAMES.index(other)}', [1.0])
    r = client.result(handle, 150)
    assert r.status == GoalStatus.STATUS_SUCCEEDED, r.result
    assert r.result.state == 'delivered' and r.result.robots == [other], r.result
    assert r.result.attempts == 2, r.result
    states = client.states(handle)
    assert 'queued' in states[states.index('to_pickup'):], states       # re-queued, then again
    assert visited_in_order(client.tracks[other], [pick, drop], killed), client.tracks[other][-1]
    # The killed robot never reached the pick-up.
    assert not visited_in_order(client.tracks[victim], [pick], since)
    print(f'{victim} killed mid-task; {other} delivered it {time.monotonic() - killed:.1f} s later')
