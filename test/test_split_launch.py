"""The split launch (``omnifleet launch --role fleet`` / ``--role robot --robot NAME``) in the network
island: one namespace for the fleet, one per robot, each running its own launcher (real processes),
DDS between them over the island's interfaces, not loopback, discovered by multicast, every process
on the deployment's Fast DDS profile (omnifleet_ros/fastdds_fleet.xml). A FleetMove of every robot
succeeds, judged on the simulators' ground truth (every robot within 3 cm of its goal, no two true
centres closer than two footprint radii, no collision line from any simulator or the fleet's contact
watch). Then the launcher's refusals of bad role arguments (exit 2, naming the flag). FleetMoves of 4
robots under 5 % loss and 50 ms delay, and the link faults, are test/test_island_faults.py's."""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omnifleet_ros.cli import launch, main as cli_main
from omnifleet_ros.network_island import DDS_ENV, Island, available
from omnifleet_ros.testing import new_collision_lines, omnifleet_command, ros_env, unique_domain_id
from island_deployment import common_args, stop_together

MOVER = str(Path(__file__).with_name('island_fleet_move.py'))
# 2 robots: the role split and multicast discovery; test_island_faults moves 4 under the faults.
N_ROBOTS = 2
ROBOTS = [f'robot{i}' for i in range(1, N_ROBOTS + 1)]
COLLISION_M = 0.30              # two footprint radii
COMMON = common_args(N_ROBOTS)
pytestmark = pytest.mark.timeout(300)
needs_island = pytest.mark.skipif(available() is not None, reason=f'no island: {available()}')


def cell(c: int, r: int, theta: float = 0.0) -> list[float]:
    return [(c + 0.5) * 0.5, (r + 0.5) * 0.5, theta]


# The robots start on the top aisle, robot1 at cell (0, 0) and the others along +x; the other
# layout is the aisle below in reverse order (robot1 last), reached through the cross aisles at
# columns 0 and 5, so that the robots' paths cross and some must wait for others.
LAYOUTS = {'start': [cell(i, 0) for i in range(N_ROBOTS)],
           'below': [cell(N_ROBOTS - 1 - i, 2, math.pi / 2) for i in range(N_ROBOTS)]}


@pytest.fixture(scope='module')
def split():
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', **DDS_ENV)
    with Island(['fleet', *ROBOTS]) as island:
        began = time.monotonic()
        launchers = {'fleet': island.run('fleet', omnifleet_command('launch', *COMMON, '--role', 'fleet'),
                                         env, name='fleet:launch')}
        for robot in ROBOTS:
            launchers[robot] = island.run(
                robot, omnifleet_command('launch', *COMMON, '--role', 'robot', '--robot', robot),
                env, name=f'{robot}:launch')
        mover = None
        try:
            for host, proc in launchers.items():
                proc.wait_for_line(r'\[launch\] ready: role ', 150)
            mover = island.run('fleet', [sys.executable, MOVER, ','.join(ROBOTS)], env,
                               name='fleet:mover', stdin=True)
            mover.wait_for_line(r'^ready$', 60)
            print(f'every role ready and the mover too in {time.monotonic() - began:.1f} s')
            yield {'island': island, 'launchers': launchers, 'mover': mover, 'at': 'start'}
        finally:
            took = stop_together([p for p in (mover, *launchers.values()) if p is not None])
            print(f'ended (s after the stop): {took}')
            for host, proc in launchers.items():
                print(f'--- {host} launcher:\n{proc.output_tail(40)}')
    # Leaving the island ended every process by its pid and removed the namespaces.
    left = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert f'{island.prefix}-' not in left, f'namespaces left behind: {left}'


def move_every_robot(split) -> dict:
    """A FleetMove of every robot to the other layout; asserts success on ground truth."""
    target = 'below' if split['at'] == 'start' else 'start'
    goals = LAYOUTS[target]
    mover = split['mover']
    start = len(mover.lines)
    new_collision_lines()
    mover.send(json.dumps({'goals': goals, 'timeout_s': 150}) + '\n')
    answer = json.loads(mover.wait_for_line(r'^result (.*)', 170, start=start).group(1))
    print(f'move to {target}: {answer["seconds"]} s, closest {answer["min_gap_m"]} m '
          f'{answer["min_gap_pair"]}')
    assert answer['accepted'], answer
    assert answer['status'] == 4 and answer['error_code'] == 0, answer           # SUCCEEDED
    assert all(code == 0 for code, _ in answer['outcomes'].values()), answer['outcomes']
    for robot, (x, y, _) in zip(ROBOTS, goals):
        tx, ty, _ = answer['truth'][robot]
        assert math.hypot(tx - x, ty - y) < 0.03, (robot, answer['truth'][robot], (x, y))
    assert answer['min_gap_m'] > COLLISION_M, answer
    assert new_collision_lines() == []
    split['at'] = target
    return answer


@needs_island
def test_every_role_is_ready_and_a_fleet_move_succeeds_across_the_island(split):
    fleet = split['launchers']['fleet'].output
    assert 'started contact_watch pid' in fleet and 'started fleet_planner pid' in fleet
    assert 'started mock_bridge' not in fleet and 'started dock_coordinator' not in fleet
    for robot in ROBOTS:
        out = split['launchers'][robot].output
        assert f'started navigate_server[{robot}] pid' in out and 'started fleet_planner' not in out
    before = split['island'].stats()
    move_every_robot(split)
    after = split['island'].stats()
    for robot in ROBOTS:              # the robots' traffic crossed the switch, both ways
        assert after[robot]['frames_up'] - before[robot]['frames_up'] > 1000, after[robot]
        assert after[robot]['frames_down'] - before[robot]['frames_down'] > 100, after[robot]


# The launcher's role arguments ------------------------------------------------------------------

@pytest.mark.parametrize('args, message', [
    (['--role', 'robot'], '--robot: --role robot needs'),
    (['--role', 'robot', '--robot', 'robot9'], "--robot: unknown robot 'robot9'"),
    (['--robot', 'robot1'], '--robot: only with --role robot'),
    (['--role', 'fleet', '--no-fleet'], '--no-fleet: '),
    (['--role', 'boat'], "argument --role: invalid choice: 'boat'"),
    (['--role', 'robot', '--robot', 'robot1', '--dashboard'], '--dashboard: served by --role fleet'),
])
def test_a_bad_role_combination_exits_2_naming_the_flag(args, message, capsys):
    # In this process (the launcher refuses before it starts anything): main() as the CLI runs it.
    try:
        code = cli_main(['launch', '--sim', '--robots', '2', *args])
    except SystemExit as exc:           # argparse's own refusals
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err


def _specs(role: str, names: list[str], **options) -> dict[str, list[str]]:
    args = argparse.Namespace(**{**dict(sim=True, sim_serial=False, noise='ideal', seed=0,
                                        group_size=0, controller='', localization='fused',
                                        bridge_rate=50.0, no_fleet=False), **options})
    poses = {n: (0.25 + i * 0.5, 0.25, 0.0) for i, n in enumerate(names)}
    return {s.name: s.argv for s in launch.build_children(names, poses, args, 'm.map', 0.5, role=role)}


def test_each_role_starts_its_share_and_the_default_every_node():
    every = _specs('all', ['robot1', 'robot2'])
    assert sorted(every) == ['dock_coordinator', 'fleet_planner', 'localization[robot1-robot2]',
                             'mock_bridge[robot1-robot2]', 'navigate_server[robot1-robot2]',
                             'task_dispatcher']
    robot = _specs('robot', ['robot2'])
    assert sorted(robot) == ['localization[robot2]', 'mock_bridge[robot2]', 'navigate_server[robot2]']
    assert '__node:=mock_bridge_robot2' in robot['mock_bridge[robot2]']   # unique across machines
    assert '__node:=navigate_server_robot2' in robot['navigate_server[robot2]']
    fleet = _specs('fleet', ['robot1', 'robot2'])
    assert sorted(fleet) == ['contact_watch', 'fleet_planner', 'task_dispatcher']
    assert 'robots:=[robot1, robot2]' in fleet['contact_watch']


def test_no_tasks_and_no_docking_leave_out_the_dispatcher_and_the_coordinator_and_their_waits():
    names = ['robot1', 'robot2']
    assert sorted(_specs('all', names, no_tasks=True, no_docking=True)) == [
        'fleet_planner', 'localization[robot1-robot2]', 'mock_bridge[robot1-robot2]',
        'navigate_server[robot1-robot2]']
    assert 'task_dispatcher' in _specs('all', names, no_docking=True)
    assert 'dock_coordinator' in _specs('all', names, no_tasks=True)
    base = dict(sim=True, sim_serial=False, no_fleet=False, localization='fused', robot='',
                record='')
    move_only = launch.readiness(argparse.Namespace(**base, no_tasks=True, no_docking=True), names,
                                 'all')
    assert (move_only.fleet, move_only.tasks, move_only.dock) == (True, False, False)


def test_each_role_waits_for_what_it_needs_and_a_recording_launch_for_the_recorder():
    base = dict(sim=True, sim_serial=False, no_fleet=False, localization='fused', robot='')
    every = launch.readiness(argparse.Namespace(**base, record=''), ['robot1', 'robot2'], 'all')
    assert (every.fleet, every.dock, every.recorded) == (True, True, ())
    assert every.followed == 'localization/pose'
    recording = launch.readiness(argparse.Namespace(**base, record='bag'), ['robot1'], 'all')
    # The bag holds the robot's streams and the collisions from the ready line on.
    assert {'/robot1/odom', '/robot1/localization/pose', '/robot1/ground_truth',
            '/sim/collisions'} <= set(recording.recorded)
    robot = launch.readiness(argparse.Namespace(**{**base, 'robot': 'robot2'}, record=''),
                             ['robot2'], 'robot')
    assert (robot.fleet, robot.dock, robot.probe) == (False, False, 'omnifleet_launch_probe_robot2')
    fleet = launch.readiness(argparse.Namespace(**base, record=''), ['robot1', 'robot2'], 'fleet')
    assert (fleet.fleet, fleet.dock, fleet.probe) == (True, False, 'omnifleet_launch_probe_fleet')
