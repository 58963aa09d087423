"""Link faults of a split deployment of 4 robots in the network island (docs/network.md): one
namespace for the fleet (``omnifleet launch --role fleet``), one per robot (``--role robot``), real
processes, DDS over the island's interfaces, one island for the whole module (the faults in turn).
Every verdict is taken on the simulators' ground truth, read by a probe inside each robot's
namespace (test/island_truth.py), so a robot is watched while its link to the fleet is dark; the
fleet's view comes from a FleetMove client in the fleet namespace (test/island_fleet_move.py
--events: feedback, /fleet/robot_modes and the published plans, each with its receive time on the
machine's monotonic clock, which every namespace shares).

The deployment is the one docs/network.md gives for WiFi: multicast blocked on every link, the fleet
host lists the robots' addresses (ROS_STATIC_PEERS; a participant answers one that found it by
unicast, so the robots list nothing and do not discover one another), every process on the Fast DDS
profile without type propagation (omnifleet_ros/fastdds_fleet.xml).

- Multicast blocked: of two probes started together in the fleet namespace, the one without static
  peers hears nothing of robot1, the one with them hears it; the deployment discovered itself.
- A FleetMove of all 4 robots (their paths cross, some wait) succeeds with 5 % of the frames lost on
  every link, and one back with every link delayed 50 +- 20 ms.
- A 2 s blackout of a robot that waits for another mid-path: on ground truth it never leaves the
  cells cleared for it when its link went dark (its movement authority), although the way ahead
  clears meanwhile; the fleet names it unresponsive; no robot enters a cell before the robot it
  depends on has left it; after the link returns the robot is rediscovered and the move completes.
- A blackout of 30 s or more (until the FleetMove ends, and at least 30 s) of a robot mid-path: it
  drives its authority to its end and stops there; the fleet re-plans another around it (never into
  a cell of that authority), and the other three reach their goals; the goal reports the dark robot
  unresponsive by name; after the link returns the robot is rediscovered and a new FleetMove of all
  4 succeeds.
- The fleet planner killed mid-mission (SIGKILL; the fleet launcher restarts it): the robots stop
  within the cells cleared for them, at rest at a cell centre; the restarted planner says when it
  sees every robot (pose and navigate server), and a new FleetMove of all 4 succeeds.
Every move: no two true centres closer than two footprint radii, never two robots in one cell, no
collision line. robot1 and robot2 play each fault (they meet at column 0); robot3 and robot4 move
along the top aisle in the same goals. Prints the time to report and the rediscovery time of each
blackout. The robots move on from where the test before left them, so the tests run in this order.
The deployment and the judges are test/island_deployment.py, which bench/network.py shares.
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from omnifleet_ros.network_island import PROFILES, Island, available
from omnifleet_ros.testing import node_command, ros_env, unique_domain_id
from island_deployment import (TRUTH, Deployment, adg_violations, assert_arrived, assert_safe,
                               authority, blackout, cell, cell_of, centre, common_args, first_state,
                               outside, plans_before, restore, stop_together)

ROBOTS = ['robot1', 'robot2', 'robot3', 'robot4']
# FleetMoves only: the fleet role without the task dispatcher (one process fewer, and none of its
# pose subscriptions across the island's switch).
COMMON = common_args(len(ROBOTS)) + ['--no-tasks']
# The fleet names a silent robot unresponsive after 1.2 s (+ one 0.1 s tick); the issue asks for
# 2 s; at load 10 a kill was reported in 2.9 s (test_fleet_ros): the bound holds at such loads.
REPORT_BOUND_S = 5.0
REDISCOVERY_BOUND_S = 15.0
pytestmark = pytest.mark.timeout(600)
needs_island = pytest.mark.skipif(available() is not None, reason=f'no island: {available()}')


@pytest.fixture(scope='module')
def faults():
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    with Island(['fleet', *ROBOTS]) as island:
        for host in island.hosts:
            island.set_profile(host, PROFILES['no_multicast'])
        peers = {'ROS_STATIC_PEERS': ';'.join(island.address(r) for r in ROBOTS)}
        deployment = Deployment(island, env, ROBOTS, COMMON, fleet_env=peers,
                                base=PROFILES['no_multicast'])
        try:
            began = time.monotonic()
            deployment.start_robots()
            deployment.start_fleet(respawn=True)     # (the planner restart below)
            print(f'every role, the probes and the mover ready in {time.monotonic() - began:.1f} s '
                  f'(load average {os.getloadavg()[0]:.1f}); frames the island\'s queues dropped: '
                  f'{ {h: v["queue_dropped"] for h, v in island.stats().items()} }')
            yield deployment
        finally:
            deployment.stop()
            for host, proc in deployment.launchers.items():
                print(f'--- {host} launcher:\n{proc.output_tail(30)}')
    left = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert f'{island.prefix}-' not in left, f'namespaces left behind: {left}'


def every_robot(d: Deployment, goals: dict, timeout_s: float = 150.0) -> dict:
    """A FleetMove of every robot to ``goals``; asserts success on ground truth."""
    since = d.marks()
    d.send(goals, timeout_s=timeout_s)
    answer = d.result(since)
    assert answer['accepted'], answer
    assert answer['status'] == 4 and answer['error_code'] == 0, answer        # SUCCEEDED
    assert all(code == 0 for code, _ in answer['outcomes'].values()), answer['outcomes']
    assert_arrived(answer, goals, ROBOTS)
    closest = assert_safe({r: d.truth(r, since) for r in ROBOTS})
    answer['closest'] = closest
    return answer


# The tests ------------------------------------------------------------------------------------

@needs_island
def test_with_multicast_blocked_the_deployment_discovered_itself_by_static_peers(faults):
    d = faults
    island = d.island
    before = island.stats()
    # Of two probes started together in the fleet's namespace, the one with the static peers hears
    # robot1's ground truth and the one without hears nothing.
    blind = island.run('fleet', [sys.executable, TRUTH, 'robot1'], d.env, name='fleet:blind',
                       stdin=True)
    sighted = island.run('fleet', [sys.executable, TRUTH, 'robot1'], d.fleet_env,
                         name='fleet:sighted', stdin=True)
    try:
        sighted.wait_for_line(r'^ready$', 60)
        heard = time.monotonic()
        # SPDP announces a participant at once and then every few seconds: 5 s past the sighted
        # probe's first message, the blind one would have heard robot1 by multicast.
        with pytest.raises(TimeoutError):
            blind.wait_for_line(r'^ready$', 5.0)
        after = island.stats()
        print(f'multicast blocked: the sighted probe heard robot1, the blind one nothing in '
              f'{time.monotonic() - heard:.1f} s more; multicast frames dropped on the fleet\'s '
              f'link {after["fleet"]["multicast_blocked"] - before["fleet"]["multicast_blocked"]}, '
              f'on robot1\'s {after["robot1"]["multicast_blocked"]}')
        assert after['fleet']['multicast_blocked'] > before['fleet']['multicast_blocked']
        assert after['robot1']['multicast_blocked'] > 0
    finally:
        stop_together([blind, sighted])


# The robots start on the top aisle, robot1 at (0, 0) and the others along +x; the other layout is
# the aisle below in reverse order (robot1 last), reached through the cross aisles at columns 0 and
# 5, so that the robots' paths cross and some must wait for others.
START = {r: cell(i, 0) for i, r in enumerate(ROBOTS)}
BELOW = {r: cell(len(ROBOTS) - 1 - i, 2, math.pi / 2) for i, r in enumerate(ROBOTS)}


def move_under(d: Deployment, profile: str, goals: dict) -> tuple[dict, dict, dict]:
    """Every link on ``profile`` for one FleetMove of every robot; the answer and the switch's
    stats before and after."""
    d.set_every_link(d.under(profile))
    try:
        before = d.island.stats()
        answer = every_robot(d, goals)
        return answer, before, d.island.stats()
    finally:
        d.set_every_link(d.base)


@needs_island
def test_a_fleet_move_of_4_robots_succeeds_with_5_percent_loss_on_every_link(faults):
    answer, before, after = move_under(faults, 'loss5', BELOW)
    lost = {r: sum(after[r][k] - before[r][k] for k in ('lost_up', 'lost_down')) for r in ROBOTS}
    print(f'loss5: move {answer["seconds"]} s, closest {answer["closest"]:.3f} m; frames lost on '
          f'each robot\'s link {lost}')
    assert all(n > 50 for n in lost.values()), lost


@needs_island
def test_a_fleet_move_of_4_robots_succeeds_with_every_link_delayed_50_ms(faults):
    answer, before, after = move_under(faults, 'delay50', START)
    print(f'delay50: move {answer["seconds"]} s, closest {answer["closest"]:.3f} m')


def start_recorder(d: Deployment, bag) -> object:
    """A recorder in the fleet's namespace of every robot's odom, once it holds each."""
    topics = ', '.join(f'/{r}/odom' for r in ROBOTS)
    recorder = d.island.run('fleet', node_command('recorder', '-p', f'output:={bag}',
                                                  '-p', f'topics:=[{topics}]'),
                            d.fleet_env, name='fleet:recorder')
    for robot in ROBOTS:
        recorder.wait_for_line(rf'recorder: first message on /{robot}/odom', 60)
    return recorder


def odom_in_bag(bag) -> dict[str, list[tuple[float, float]]]:
    """Each robot's odom in the bag: (header stamp [s], receive time [s]) in the bag's order."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out: dict[str, list[tuple[float, float]]] = {r: [] for r in ROBOTS}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, received_ns, raw in reader.messages():
            stamp = reader.deserialize(raw, connection.msgtype).header.stamp
            out[connection.topic.split('/')[1]].append((stamp.sec + stamp.nanosec * 1e-9,
                                                        received_ns * 1e-9))
    return out


def largest_gap(stamps: list[float]) -> tuple[float, int]:
    """The largest step between consecutive stamps [s] and the index of the one after it."""
    steps = [(b - a, i + 1) for i, (a, b) in enumerate(zip(stamps, stamps[1:]))]
    return max(steps) if steps else (0.0, 0)


@needs_island
def test_a_2_s_blackout_of_a_waiting_robot_keeps_it_within_its_authority_and_the_move_completes(
        faults, tmp_path):
    d = faults
    # The fleet side records every robot's odom through the blackout (issue 15 item 5: a bag shows
    # the gap, not garbage).
    bag = tmp_path / 'bag'
    recorder = start_recorder(d, bag)
    try:
        # robot1 (0,0) -> (2,2) down the cross aisle at column 0; robot2 (1,0) -> (1,4) behind it: each of
        # robot2's first three moves waits for robot1 to leave the cell. robot3 and robot4 east along
        # the top aisle.
        goals = {'robot1': cell(2, 2), 'robot2': cell(1, 4), 'robot3': cell(8, 0), 'robot4': cell(9, 0)}
        since = d.marks()
        d.send(goals)
        # robot2 waits in (0,0) for robot1 to leave (0,1); robot1 has just entered (0,2): the way
        # opens for robot2 within a second, but its link goes dark now.
        d.wait_truth('robot1', since, lambda x, y: cell_of(x, y) == (0, 2), 40, 'entered (0,2)')
        t0 = blackout(d, 'robot2')
        time.sleep(max(0.0, t0 + 2.0 - time.monotonic()))     # the fault lasts 2 s
        t1 = restore(d, 'robot2')
        answer = d.result(since)
        tracks = {r: d.truth(r, since) for r in ROBOTS}
        feedback = d.events('feedback', since)     # (during a mission the loss is named there)
        plans = plans_before(d, since, t0)

        cleared = authority(plans, tracks, 'robot2', t0)
        opened = authority(plans, tracks, 'robot2', t1)
        reported = first_state(feedback, 'robot2', t0, lambda s: s == 'unresponsive')
        back = first_state(feedback, 'robot2', t1, lambda s: s != 'unresponsive')
        closest = assert_safe(tracks)
        print(f'2 s blackout of robot2 at {t0:.2f}: cleared {cleared}; reported unresponsive in the '
              f'FleetMove feedback after {(reported or math.nan) - t0:.2f} s; rediscovered (feedback '
              f'no longer unresponsive) {(back or math.nan) - t1:.2f} s after the link returned; move '
              f'{answer["seconds"]} s, closest {closest:.3f} m')
        assert cleared[-1] != cell_of(*goals['robot2'][:2]), f'robot2 was cleared to its goal: {cleared}'
        # The way ahead opened on ground truth while its link was dark: the authority held it back.
        assert len(opened) > len(cleared), (cleared, opened)
        assert outside(tracks['robot2'], cleared, t0, t1) == [], \
            f'robot2 left its authority {cleared} while dark'
        assert reported is not None and reported - t0 <= REPORT_BOUND_S, (reported, t0, feedback[-5:])
        assert back is not None and back - t1 <= REDISCOVERY_BOUND_S, (back, t1)
        assert adg_violations(plans, tracks, math.inf) == []
        assert answer['status'] == 4 and answer['error_code'] == 0, answer        # SUCCEEDED
        assert_arrived(answer, goals, ROBOTS)

        # The bag: robot2's odom stops for about the blackout (less the last samples its writer keeps
        # and sends again when the link returns: depth 10, 0.2 s) and goes on, in order, without a
        # repeated stamp; the other robots' odom goes on all along.
        stop_together([recorder])
        assert 'recorder: wrote' in recorder.output, recorder.output_tail(10)
        odom = odom_in_bag(bag)
        monotonic_to_epoch = time.time() - time.monotonic()
        for robot, samples in odom.items():
            stamps = [s for s, _ in samples]
            assert len(stamps) > 200, (robot, len(stamps))
            assert all(b > a for a, b in zip(stamps, stamps[1:])), \
                f'{robot}: odom stamps out of order or repeated in the bag'
            gap, after = largest_gap(stamps)
            if robot == 'robot2':
                resumed = samples[after][1] - monotonic_to_epoch        # its receive time, monotonic
                others = {r: round(largest_gap([s for s, _ in odom[r]])[0], 3) for r in ROBOTS
                          if r != robot}
                print(f'bag: robot2 odom gap {gap:.2f} s of stamps (the link dark {t1 - t0:.2f} s), '
                      f'resumed {resumed - t1:.2f} s after the link returned; the others\' largest '
                      f'gaps {others} s')
                assert 1.2 <= gap <= (t1 - t0) + 1.0, f'robot2 odom gap {gap:.2f} s, dark {t1 - t0:.2f} s'
                assert t0 < resumed <= t1 + REDISCOVERY_BOUND_S, (t0, resumed, t1)
            else:
                assert gap < 0.8, f'{robot}: odom gap of {gap:.2f} s in the bag'
    finally:
        stop_together([recorder])      # (ended once: a second stop does nothing)


LONG_BLACKOUT_S = 30.0


@needs_island
def test_a_long_blackout_stops_the_robot_at_the_end_of_its_authority_and_the_other_goes_around(
        faults):
    d = faults
    # From where the test above left them, robot1 (2,2) -> (0,1) along the aisle and up column 0;
    # robot2 (1,4) -> (4,2) down column 0 behind it and along the aisle: it waits in (0,3) for robot1
    # to leave (0,2). robot1's link goes dark once it is in (1,2) and stays dark until the FleetMove
    # has ended, and at least 30 s: the fleet re-plans robot2 the long way round (9 moves) past
    # every cell robot1 had been cleared for, which it may be driving unheard. robot3 and robot4
    # further east along the top aisle.
    goals = {'robot1': cell(0, 1), 'robot2': cell(4, 2), 'robot3': cell(12, 0), 'robot4': cell(13, 0)}
    heard = ['robot2', 'robot3', 'robot4']
    since = d.marks()
    d.send(goals, fresh=heard)
    d.wait_truth('robot1', since, lambda x, y: math.dist((x, y), centre((1, 2))) < 0.1, 40,
                 'reached (1,2)')
    t0 = blackout(d, 'robot1')
    try:
        answer = d.result(since, timeout_s=150)
        time.sleep(max(0.0, t0 + LONG_BLACKOUT_S - time.monotonic()))  # the fault lasts >= 30 s
    finally:
        t1 = restore(d, 'robot1')
    tracks = {r: d.truth(r, since) for r in ROBOTS}
    feedback = d.events('feedback', since)
    plans = plans_before(d, since, t0)
    replanned = [t for t, (name, *_cells) in d.events('plan', since) if t > t0 and name == 'robot2']
    cleared = authority(plans, tracks, 'robot1', t0)
    reported = first_state(feedback, 'robot1', t0, lambda s: s == 'unresponsive')
    back_at = d.wait_event('modes', since, 'robot1', t1, lambda s: s != 'unresponsive',
                           REDISCOVERY_BOUND_S, 'named responsive again')
    named = first_state(d.events('modes', since), 'robot1', t0, lambda s: s == 'unresponsive')
    closest = assert_safe(tracks)
    print(f'{t1 - t0:.1f} s blackout of robot1 at {t0:.2f}: cleared {cleared}; reported '
          f'unresponsive in the feedback after {(reported or math.nan) - t0:.2f} s, in '
          f'/fleet/robot_modes (idle once the goal ended) after {(named or math.nan) - t0:.2f} s; '
          f'robot2 re-planned {(replanned[0] if replanned else math.nan) - t0:.2f} s after the '
          f'blackout began; rediscovered (robot modes) {(back_at or math.nan) - t1:.2f} s after '
          f'the link returned; move {answer["seconds"]} s, closest {closest:.3f} m')
    # robot1: within its authority while dark, and stopped at its end.
    assert outside(tracks['robot1'], cleared, t0, t1) == [], f'robot1 left its authority {cleared}'
    last = [(x, y) for t, x, y in tracks['robot1'] if t1 - 1.0 <= t <= t1]
    assert last and max(math.dist(p, last[-1]) for p in last) < 0.01, 'robot1 still moving'
    assert math.dist(last[-1], centre(cleared[-1])) < 0.03, (last[-1], cleared[-1])
    # The fleet: robot1 named, robot2 re-planned around it, and the others arrived.
    assert reported is not None and reported - t0 <= REPORT_BOUND_S, (reported, t0)
    assert replanned, 'robot2 was not re-planned'
    entered = [f'{t:.2f}: {cell_of(x, y)}' for t, x, y in tracks['robot2']
               if t0 <= t <= t1 and cell_of(x, y) in set(cleared)]
    assert entered == [], f'robot2 entered robot1\'s authority {cleared} while robot1 was dark'
    assert adg_violations(plans, tracks, replanned[0]) == []
    assert answer['error_code'] == 4, answer                      # ROBOT_UNRESPONSIVE
    assert 'robot1 unresponsive' in answer['error_msg'], answer
    assert all(answer['outcomes'][r][0] == 0 for r in heard), answer['outcomes']
    assert_arrived(answer, goals, heard)

    # The link is back: robot1 was rediscovered (above) and a new FleetMove of all 4 succeeds.
    assert named is not None and named < t1, 'robot1 was not named unresponsive in the robot modes'
    every_robot(d, {'robot1': cell(0, 0), 'robot2': cell(3, 2), 'robot3': cell(8, 0),
                    'robot4': cell(9, 0)})


@needs_island
def test_a_fleet_planner_killed_mid_mission_leaves_the_robots_within_their_authority_and_comes_back(
        faults):
    d = faults
    fleet = d.launchers['fleet']
    # From where the test above left them: robot1 (0,0) -> (4,2) down column 0 and along the aisle;
    # robot2 (3,2) -> (0,3) the other way along that aisle and down column 0: robot1 waits in (0,1)
    # for robot2 to pass. Once robot1 is in (0,1) the fleet planner is killed (SIGKILL by its pid:
    # no goodbye); the robots carry on with the navigate goals they hold, and no further: each
    # stops within the cells it had been cleared for (robot1 in (0,1), robot2 at its goal; robot3
    # and robot4, sent east along the top aisle with nobody to wait for, at theirs).
    goals = {'robot1': cell(4, 2), 'robot2': cell(0, 3), 'robot3': cell(12, 0), 'robot4': cell(13, 0)}
    since = d.marks()
    d.send(goals, timeout_s=15.0)
    d.wait_truth('robot1', since, lambda x, y: cell_of(x, y) == (0, 1), 40, 'entered (0,1)')
    pids = [int(m) for m in re.findall(r'\[launch\] (?:re)?started fleet_planner pid (\d+)',
                                        fleet.output)]
    start = len(fleet.lines)
    t0 = time.monotonic()
    os.kill(pids[-1], signal.SIGKILL)
    restarted = fleet.wait_for_line(r'\[launch\] restarted fleet_planner pid (\d+)', 30, start=start)
    fleet.wait_for_line(r'fleet_planner: ready', 60, start=start)
    up = time.monotonic()
    # The restarted planner says when it sees every robot (pose and navigate server).
    seen = fleet.wait_for_line(r'every robot seen .* ([0-9.]+) s after start', 60, start=start)
    answer = d.result(since, timeout_s=60)           # the killed planner's goal: no result
    assert answer['status'] is None, answer
    # Every robot at rest before the new goal: the last second of its truth moved < 1 cm.
    deadline = time.monotonic() + 40
    while True:
        tracks = {r: d.truth(r, since) for r in ROBOTS}
        now = time.monotonic()
        recent = {r: [(x, y) for t, x, y in tracks[r] if t >= now - 1.0] for r in ROBOTS}
        if all(len(p) > 10 and max(math.dist(q, p[-1]) for q in p) < 0.01 for p in recent.values()):
            break
        assert now < deadline, 'the robots did not come to rest after the fleet planner died'
        time.sleep(0.2)
    t1 = time.monotonic()
    plans = plans_before(d, since, t0)
    for robot in ROBOTS:
        cleared = authority(plans, tracks, robot, t0)
        assert outside(tracks[robot], cleared, t0, t1) == [], f'{robot} left its authority {cleared}'
        stop = recent[robot][-1]
        assert any(math.dist(stop, centre(c)) < 0.03 for c in cleared), (robot, stop, cleared)
    closest = assert_safe(tracks)
    assert adg_violations(plans, tracks, t1) == []
    print(f'fleet planner pid {pids[-1]} killed at {t0:.2f}; restarted as pid {restarted.group(1)}, '
          f'ready {up - t0:.1f} s after the kill, every robot seen {seen.group(1)} s after its '
          f'start; the robots at rest {t1 - t0:.1f} s later at '
          f'{ {r: cell_of(*recent[r][-1]) for r in ROBOTS} }, closest {closest:.3f} m')
    # The restarted planner takes the robots' state from their topics: a new FleetMove of all 4 to
    # the same goals succeeds.
    answer = every_robot(d, goals)
    print(f'after the restart: move {answer["seconds"]} s')
