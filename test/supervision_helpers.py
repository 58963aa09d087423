"""Helpers of the supervision tests: the launcher's current pid of a node (restarts included),
waiting for a restart, a FleetMove sent until the (possibly restarted) fleet takes it, and checks
on the simulator's ground truth (never on what the system says of itself)."""
from __future__ import annotations

import contextlib
import math
import re
import time

from action_msgs.msg import GoalStatus

from fleet_client import FOOTPRINT_RADIUS_M, FleetClient
from omnifleet_core.sim import truth_steps
from omnifleet_ros.commander_watch import publisher_gid
from omnifleet_ros.testing import Process, omnifleet_command, ros_env

COLLISION_M = 2 * FOOTPRINT_RADIUS_M


@contextlib.contextmanager
def launched_two_robots(domain: int, tail_lines: int, prepare=None):
    """Two ideal robots on odometry poses, launched without the task dispatcher (nobody here
    sends tasks); yields (client, launcher) once the fleet is ready over DDS (``prepare(client)``
    runs before that wait); ends both, printing the launcher's last ``tail_lines`` lines."""
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '2', '--noise', 'ideal',
                                         '--localization', 'odom', '--no-tasks'),
                       ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 150)
        client = FleetClient(domain, ['robot1', 'robot2'])
        if prepare is not None:
            prepare(client)
        client.wait_ready()
        yield client, launcher
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(tail_lines))


def cell(c: int, r: int, theta: float = 0.0) -> tuple[float, float, float]:
    return ((c + 0.5) * 0.5, (r + 0.5) * 0.5, theta)


def current_pid(launcher: Process, name: str) -> int:
    """The pid the launcher last started ``name`` with (``started``/``restarted NAME pid N``)."""
    found = re.findall(rf'(?:started|restarted) {re.escape(name)} pid (\d+)', launcher.output)
    assert found, f'the launcher never started {name}'
    return int(found[-1])


def spin_until_line(client: FleetClient, launcher: Process, pattern: str, since: int,
                    timeout_s: float) -> re.Match:
    """Spin the client (its ground-truth watch goes on) until a launcher line after ``since``
    matches ``pattern``."""
    regex = re.compile(pattern)
    deadline = time.monotonic() + timeout_s
    while True:
        for line in launcher.lines[since:]:
            m = regex.search(line)
            if m:
                return m
        if time.monotonic() > deadline:
            raise TimeoutError(f'no /{pattern}/ within {timeout_s} s:\n{launcher.output_tail(60)}')
        client.spin_for(0.1)


def wait_restarted(client: FleetClient, launcher: Process, name: str, since: int,
                   timeout_s: float = 60.0) -> int:
    """Wait for the launcher's ``restarted NAME pid N`` after output line ``since``, then for the
    restarted node's ``ready`` line; returns the new pid."""
    m = spin_until_line(client, launcher, rf'\[launch\] restarted {re.escape(name)} pid (\d+)',
                        since, timeout_s)
    spin_until_line(client, launcher, rf'^\[{re.escape(name)}\] .*: ready$', since, timeout_s)
    return int(m.group(1))


#: The statuses (on /diagnostics, 1 Hz) of the two readers of a robot's pose that a FleetMove needs:
#: the fleet planner's (its liveness verdict) and the navigate server's (it refuses goals on a stale
#: pose), each with the age of the newest pose it took.
FLEET_READERS = ('fleet_planner: liveness', 'navigate_server: goal')


def wait_fleet_hears(client: FleetClient, names: list[str], timeout_s: float = 60.0,
                     fresh_s: float = 0.5) -> None:
    """Wait until, for each robot, the fleet planner and the navigate server each say in a status
    that arrives after this call that their newest pose is younger than ``fresh_s`` (the planner:
    and that the robot is responsive): their own readers have the robot's pose stream, not only
    the test's. Each DDS participant discovers a restarted publisher on its own."""
    from diagnostic_msgs.msg import DiagnosticArray
    from omnifleet_ros.diagnostics import LEVEL_NAMES, level_value
    wanted = {f'{n}/{reader}': n for n in names for reader in FLEET_READERS}
    last: dict[str, str] = {}
    heard: set[str] = set()

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name not in wanted:
                continue
            age = next((v.value for v in s.values if v.key == 'pose_age_s'), 'never')
            level = LEVEL_NAMES.get(level_value(s.level), 'ERROR')
            last[s.name] = f'{level} {s.message!r}, pose age {age} s'
            responsive = level == 'OK' or not s.name.endswith(FLEET_READERS[0])
            if responsive and age != 'never' and float(age) < fresh_s:
                heard.add(s.name)

    sub = client.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
    try:
        client.spin_while_not(lambda: heard >= set(wanted), timeout_s,
                              lambda: f'a fresh pose of {names} in the statuses {sorted(wanted)} '
                                      f'(last said: {last})')
    finally:
        client.node.destroy_subscription(sub)


class TruthSteps(truth_steps.TruthSteps):
    """The jumps in each robot's ground truth (omnifleet_core.sim.truth_steps), heard on the
    client's node: a world that did not survive a simulator restart shows as one. Each message is
    judged on its header stamp and its publisher's gid (a restarted simulator is a new one)."""

    def __init__(self, client: FleetClient):
        from nav_msgs.msg import Odometry
        super().__init__()
        for name in client.robots:
            client.node.create_subscription(Odometry, f'/{name}/ground_truth',
                                            lambda m, info, n=name: self._on(n, m, info), 100)

    def _on(self, name: str, msg, info) -> None:
        p, stamp = msg.pose.pose.position, msg.header.stamp
        self.add(name, publisher_gid(info), stamp.sec + stamp.nanosec * 1e-9, p.x, p.y)


def wait_still(client: FleetClient, timeout_s: float = 40.0, window_s: float = 1.0,
               tolerance_m: float = 0.003) -> dict:
    """Wait until no robot's ground truth moves more than ``tolerance_m`` over ``window_s``."""
    deadline = time.monotonic() + timeout_s
    before = dict(client.truth)
    while time.monotonic() < deadline:
        client.spin_for(window_s)
        now = dict(client.truth)
        if all(math.hypot(now[n].x - before[n].x, now[n].y - before[n].y) < tolerance_m
               for n in client.robots):
            return now
        before = now
    raise AssertionError(f'the robots did not come to rest within {timeout_s} s: {client.truth}')


def wait_moving(client: FleetClient, start: dict, distance_m: float = 0.08,
                timeout_s: float = 30.0) -> None:
    """Wait until some robot's ground truth is ``distance_m`` from where it was in ``start``."""
    client.spin_while_not(
        lambda: any(math.hypot(client.truth[n].x - start[n].x, client.truth[n].y - start[n].y)
                    > distance_m for n in client.robots), timeout_s, 'no robot started moving')


def send_until_accepted(client: FleetClient, goal, timeout_s: float = 40.0):
    """The goal, sent again (after 1 s) while the fleet rejects it (a restarted node is not yet
    heard, or a robot not yet responsive again); the accepted handle."""
    deadline = time.monotonic() + timeout_s
    reasons = []
    while True:
        client.rejections.clear()
        try:
            handle = client.send(goal, timeout_s=10.0)
        except TimeoutError as exc:      # a restarted planner not yet matched
            reasons.append(str(exc))
            handle = None
        if handle is not None and handle.accepted:
            return handle
        if handle is not None:
            try:
                reasons.append(client.rejection_reason(goal, timeout_s=2.0))
            except TimeoutError:
                reasons.append('(no reason published)')
        if time.monotonic() > deadline:
            raise AssertionError(f'the fleet did not take the goal within {timeout_s} s: {reasons}')
        client.spin_for(1.0)


def assert_at_goals(client: FleetClient, response, goal, tolerance_m: float = 0.02) -> None:
    """The FleetMove succeeded and every robot's true position is within ``tolerance_m``."""
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    truths = client.fresh_truth()
    for name, g in zip(goal.robots, goal.goals):
        truth = truths[name]
        assert math.hypot(truth.x - g.x, truth.y - g.y) < tolerance_m, (name, truth, g)
