"""A pair task over real DDS: an ExecuteTask with ``needs_pair`` sent to /fleet/task (the task
dispatcher the launcher starts beside the fleet planner and the dock coordinator) is delivered by two
robots that stage at the pick-up, dock laterally, carry the load as one body to the drop-off and undock.

Two ideal robots on odometry poses on the default warehouse map, in one simulator: robot1 starts on
cell (0, 0), robot2 on (1, 0). The task: pick-up cell (2, 2) heading -pi/2 (robot_a there; robot_b
stages two cells on its left, (4, 2), and docks to it), drop-off cell (8, 2) down the same aisle.
Judged on ground truth (/robotN/ground_truth), never on what the fleet says of itself:

- both robots stood at their staging cells, then were docked (centres 0.28-0.32 m apart) when the carry
  began (the to_dropoff feedback), robot_a still on the pick-up;
- the docked pair's centre (midway between the two robots) stood on the drop-off cell's centre within
  DROP_TOL_M, the two never apart between the dock and there (carried as one body); after the task
  is delivered the robots are apart (undocked: more than 0.32 m), robot_a where the pair stopped;
- then both robots are parked on their cells' centres (within AT_M: the task dispatcher sends each
  back to its cell's centre; off it, a robot's body covers a neighbour's cell);
- /sim/collisions (transient local) holds no collision, and the collisions plugin sees none;
- the result says delivered, by the two robots, with its timings in order.
"""
from __future__ import annotations

import math
import time

import pytest
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import ExecuteTask
from omnifleet_interfaces.msg import Collision, Waypoint
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id
from test_tasks_dds import TaskClient, cell

pytestmark = pytest.mark.timeout(300)
NAMES = ['robot1', 'robot2']
# The pair's centre at the drop-off: the carry's FleetMove stops the pair's reference point (midway
# between the two robots) within the controller's 10 mm position tolerance of the drop-off, as the
# robots measure it; with ideal noise on odometry poses the estimate is the ground truth, and the
# docked offset adds at most the latch's misalignment (2 mm). 25 mm (a twentieth of a cell) is
# more than twice that, and still well inside the cell.
DROP_TOL_M = 0.025
AT_M = 0.05           # standing on a staging cell: within this of its centre
DOCKED_M = (0.28, 0.32)   # centre distance of two docked robots (they touch at 0.30 m)


PICK, PARTNER, DROP = cell(2, 2), cell(4, 2), cell(8, 2)


class PairTaskClient(TaskClient):
    """test_tasks_dds's client, with the collisions of the simulator and ground-truth stamps."""

    def __init__(self, domain: int):
        super().__init__(domain, 'test_pair_task_client')
        self.timed_feedback: list = []          # (arrival time [s], feedback)
        self.collisions: list[Collision] = []
        collisions_qos = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                    reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(Collision, '/sim/collisions', self.collisions.append,
                                      collisions_qos)

    def _on_truth(self, name, msg):
        p, st = msg.pose.pose.position, msg.header.stamp
        self.tracks[name].append((time.monotonic(), p.x, p.y, st.sec * 1_000_000_000 + st.nanosec))

    def here(self, name):
        return self.tracks[name][-1][1:3]


def gap(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def pair_track(tracks) -> list:
    """(t, robot1 xy, robot2 xy) at each simulator step both robots' ground truth has (one simulator
    stamps both with its clock: joined on the stamp, not on when they arrived); t: robot1's arrival."""
    two = {stamp: (x, y) for _, x, y, stamp in tracks[NAMES[1]]}
    return [(t, (x, y), two[stamp]) for t, x, y, stamp in tracks[NAMES[0]] if stamp in two]


@pytest.fixture(scope='module')
def fleet():
    domain = unique_domain_id()
    # Both robots in one process (the launcher's default group): the simulated relative-pose sensor
    # reads the other robot's beacon only within one simulator.
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '2', '--noise', 'ideal',
                                         '--localization', 'odom', '--no-respawn'),
                       ros_env(domain), 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 150)
        client = PairTaskClient(domain)
        client.spin_while_not(lambda: client.client.server_is_ready() and client.queue is not None
                              and all(client.tracks[n] for n in NAMES), 60,
                              'the task dispatcher is not ready over DDS')
        yield client, launcher
    finally:
        if client is not None:
            client.close()
        launcher.stop(timeout_s=10)
        print('launcher output:\n' + launcher.output_tail(150))


def test_a_pair_task_is_staged_docked_carried_and_undocked_on_ground_truth(fleet):
    client, _ = fleet
    goal = ExecuteTask.Goal(pickup=Waypoint(x=PICK[0], y=PICK[1], theta=-math.pi / 2),
                            dropoff=Waypoint(x=DROP[0], y=DROP[1], theta=-math.pi / 2),
                            needs_pair=True, name='long-load')
    since = time.monotonic()
    handle = client.spin_until(client.client.send_goal_async(
        goal, feedback_callback=lambda m: client.timed_feedback.append((time.monotonic(),
                                                                        m.feedback))),
        20, 'task answer')
    assert handle.accepted, client.rejection_reason(goal, 5.0)
    response = client.spin_until(handle.get_result_async(), 200, 'the pair task\'s result')
    client.spin_for(0.5)            # the last ground truth after the undock
    delivered = time.monotonic()
    r = response.result
    states = [f.state for _, f in client.timed_feedback]
    assert response.status == GoalStatus.STATUS_SUCCEEDED, (r.state, r.error_msg, states)
    assert r.state == 'delivered' and r.error_code == ExecuteTask.Result.NONE, r
    assert sorted(r.robots) == NAMES and r.attempts == 1, r
    assert 0 <= r.assigned_after_s <= r.loaded_after_s <= r.ended_after_s, r
    for state in ('to_pickup', 'loaded', 'to_dropoff'):
        assert state in states, states
    robot_a, robot_b = r.robots          # robot_a takes the pick-up, robot_b the partner cell
    # Staging, then docked at the pick-up, then docked at the drop-off, then apart (ground truth).
    samples = [(t, {NAMES[0]: p1, NAMES[1]: p2}) for t, p1, p2 in pair_track(client.tracks)
               if t >= since]
    staged = next((t for t, p in samples if gap(p[robot_a], PICK) < AT_M
                   and gap(p[robot_b], PARTNER) < AT_M), None)
    assert staged is not None, f'never staged at {PICK} / {PARTNER}'

    def centre(p):
        return ((p[robot_a][0] + p[robot_b][0]) / 2, (p[robot_a][1] + p[robot_b][1]) / 2)

    # The carry starts once the pair is latched (feedback to_dropoff): docked before robot_a left
    # the pick-up. The first docked sample that arrived after that feedback is the judge, with
    # robot_a still at the pick-up: on a loaded machine (load 40) ground truth stamped before the
    # latch was still being delivered after the feedback.
    carry = next(t for t, f in client.timed_feedback if f.state == 'to_dropoff')
    docked = next((t for t, p in samples if t >= carry
                   and DOCKED_M[0] <= gap(p[robot_a], p[robot_b]) <= DOCKED_M[1]), None)
    assert docked is not None and gap(dict(samples)[docked][robot_a], PICK) < AT_M, \
        'not docked when the carry began'
    at_drop = [t for t, p in samples if t > docked and gap(centre(p), DROP) < DROP_TOL_M
               and gap(p[robot_a], p[robot_b]) <= DOCKED_M[1]]
    assert at_drop, ('the docked pair\'s centre never stood on the drop-off: closest '
                     f'{min(gap(centre(p), DROP) for t, p in samples if t > docked):.3f} m')
    carried = [(t, p) for t, p in samples if docked <= t <= at_drop[0]]
    # Carried as one body: never apart between the dock and the drop-off.
    widest = max(gap(p[robot_a], p[robot_b]) for _, p in carried)
    assert widest <= DOCKED_M[1], f'the pair came apart on its way: {widest:.3f} m'
    # Then undocked: robot_b drove off sideways, robot_a stayed where the pair set the load down
    # (where the docked pair's centre came nearest the drop-off: the first sample within reach of
    # it may be of the pair still settling, 25 mm away at load 40). Judged when they came apart:
    # the robots are parked on their cells' centres afterwards.
    apart_at = next((t for t, p in samples if at_drop[0] < t <= delivered
                     and gap(p[robot_a], p[robot_b]) > DOCKED_M[1]), None)
    assert apart_at is not None, f'still docked: {samples[-1][1]}'
    apart = dict(samples)[apart_at]
    dropped = min((p for t, p in samples if at_drop[0] <= t < apart_at),
                  key=lambda p: gap(centre(p), DROP))
    assert gap(apart[robot_a], dropped[robot_a]) < DROP_TOL_M, (apart[robot_a], dropped[robot_a])
    closest = min(gap(centre(p), DROP) for t, p in samples if t >= at_drop[0]
                  and gap(p[robot_a], p[robot_b]) <= DOCKED_M[1])

    def off_centre(name):
        x, y = client.here(name)
        cx, cy = cell(math.floor(x / 0.5), math.floor(y / 0.5))
        return math.hypot(x - cx, y - cy)

    client.spin_while_not(lambda: all(off_centre(n) < AT_M for n in NAMES), 40,
                          'both robots parked on their cells\' centres after the undock')
    assert not client.collisions, [c.description for c in client.collisions]
    print(f'pair task: {robot_a}+{robot_b} staged after {staged - since:.1f} s, docked after '
          f'{docked - since:.1f} s, at the drop-off after {at_drop[0] - since:.1f} s; result: assigned '
          f'{r.assigned_after_s:.1f} s, loaded {r.loaded_after_s:.1f} s, delivered '
          f'{r.ended_after_s:.1f} s; the docked pair\'s centre {closest * 1000:.1f} mm from the drop-off')
