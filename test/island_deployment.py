"""The split deployment in the network island and its judges on ground truth, shared by the link
fault tests (test/test_island_faults.py) and the network benchmark (bench/network.py): one
namespace for the fleet (``omnifleet launch --role fleet`` and a FleetMove client,
test/island_fleet_move.py --events), one per robot (``--role robot`` and a ground-truth probe,
test/island_truth.py), and the functions that judge a run on the simulators' ground truth: the
cells a robot may occupy without word from the fleet (its movement authority), entries into a cell
before the robot the plan has leave it first, the closest two true centres came.
"""
from __future__ import annotations

import bisect
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from omnifleet_core.fleet.adg import DependencyGraph
import dataclasses

from omnifleet_ros.network_island import DDS_ENV, PROFILES, Island, LinkProfile
from omnifleet_ros.testing import new_collision_lines, omnifleet_command

MOVER = str(Path(__file__).with_name('island_fleet_move.py'))
TRUTH = str(Path(__file__).with_name('island_truth.py'))
CELL_M = 0.5
COLLISION_M = 0.30              # two footprint radii
# The fleet completes an action when its pose of the robot is within arrive_radius_m (0.12 m) of the
# next cell's centre; on ground truth 3 cm more, so that what the fleet had cleared is inside what
# the truth says it could have cleared (the fleet's pose is odometry, a few mm off with --noise ideal).
REACHED_M = 0.15


def common_args(n_robots: int) -> list[str]:
    """The launch arguments every role of an island deployment of ``n_robots`` shares."""
    return ['--sim', '--robots', str(n_robots), '--localization', 'odom', '--noise', 'ideal',
            '--no-respawn']


def stop_together(procs, grace_s: float = 10.0) -> dict[str, float]:
    """SIGINT to every process group at once (each launcher then ends its nodes; a process fed on
    stdin gets its end of input instead), then each ended by its pid (Process.stop: SIGTERM,
    SIGKILL) if it is not gone within ``grace_s``. Returns how long each took [s]."""
    start = time.monotonic()
    for proc in procs:
        try:
            if proc.proc.stdin is not None:
                proc.proc.stdin.close()
            else:
                os.killpg(proc.pid, signal.SIGINT)
        except (ProcessLookupError, BrokenPipeError):
            pass
    took = {}
    for proc in procs:
        try:
            proc.wait(max(0.1, start + grace_s - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
        proc.stop()
        took[proc.name] = round(time.monotonic() - start, 1)
    return took


def cell(c: int, r: int, theta: float = 0.0) -> list[float]:
    return [(c + 0.5) * CELL_M, (r + 0.5) * CELL_M, theta]


def cell_of(x: float, y: float) -> tuple[int, int]:
    return int(x // CELL_M), int(y // CELL_M)


def centre(c: tuple[int, int]) -> tuple[float, float]:
    return (c[0] + 0.5) * CELL_M, (c[1] + 0.5) * CELL_M


# The deployment --------------------------------------------------------------------------------

class Deployment:
    """The launchers, one truth probe per robot (in its namespace) and the mover (fleet namespace)."""

    def __init__(self, island: Island, env: dict, robots: list[str], common: list[str],
                 fleet_env: dict | None = None, base: LinkProfile = PROFILES['clean']):
        self.island = island
        self.env = {**env, **DDS_ENV}       # every process: the deployment's Fast DDS profile
        self.base = base                   # every link's profile between faults
        self.robots = list(robots)
        self.common = list(common)         # the launch arguments every role shares
        self.ready_s = 150.0               # how long a launcher may take to say ready
        self.fleet_env = {**self.env, **(fleet_env or {})}     # the fleet host's processes
        self.launchers: dict = {}
        self.probes: dict = {}
        self.mover = None

    def start_robots(self) -> None:
        for robot in self.robots:
            self.launchers[robot] = self.island.run(
                robot, omnifleet_command('launch', *self.common, '--role', 'robot', '--robot', robot),
                self.env, name=f'{robot}:launch')
            self.probes[robot] = self.island.run(robot, [sys.executable, TRUTH, robot],
                                                 self.env, name=f'{robot}:truth', stdin=True)
        for robot in self.robots:
            self.launchers[robot].wait_for_line(r'\[launch\] ready: role ', self.ready_s)
            self.probes[robot].wait_for_line(r'^ready$', 60)

    def start_fleet(self, respawn: bool = False) -> None:
        """The fleet role; ``respawn``: its launcher restarts a node that dies."""
        args = [a for a in self.common if a != '--no-respawn' or not respawn]
        self.launchers['fleet'] = self.island.run(
            'fleet', omnifleet_command('launch', *args, '--role', 'fleet'), self.fleet_env,
            name='fleet:launch')
        self.launchers['fleet'].wait_for_line(r'\[launch\] ready: role ', self.ready_s)
        self.mover = self.island.run('fleet', [sys.executable, MOVER, ','.join(self.robots), '--events'],
                                     self.fleet_env, name='fleet:mover', stdin=True)
        self.mover.wait_for_line(r'^ready$', 60)

    def under(self, name: str) -> LinkProfile:
        """Profile ``name`` on top of the base (with multicast blocked if the base blocks it)."""
        return dataclasses.replace(PROFILES[name], multicast=self.base.multicast)

    def set_every_link(self, profile: LinkProfile) -> None:
        for host in self.island.hosts:
            self.island.set_profile(host, profile)

    def stop(self) -> None:
        procs = [p for p in (self.mover, *self.probes.values(), *self.launchers.values())
                 if p is not None]
        took = stop_together(procs)
        print(f'ended (s after the stop): {took}')

    # Reading what the processes printed --------------------------------------------------------
    def marks(self) -> dict:
        """Where each process's output stands now (the start of a move's records)."""
        return {'mover': len(self.mover.lines), **{r: len(p.lines) for r, p in self.probes.items()}}

    def truth(self, robot: str, since: dict) -> list[tuple[float, float, float]]:
        out = []
        for line in self.probes[robot].lines[since[robot]:]:
            if line.startswith('truth '):
                _, t, x, y = line.split()
                out.append((float(t), float(x), float(y)))
        return out

    def events(self, kind: str, since: dict) -> list[tuple[float, list[str]]]:
        out = []
        for line in self.mover.lines[since['mover']:]:
            if line.startswith(kind + ' '):
                parts = line.split()
                out.append((float(parts[1]), parts[2:]))
        return out

    def wait_truth(self, robot: str, since: dict, ready, timeout_s: float, what: str):
        """Wait until ``ready(x, y)`` holds for a true pose of ``robot`` since ``since``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for t, x, y in self.truth(robot, since):
                if ready(x, y):
                    return t, x, y
            time.sleep(0.05)
        raise AssertionError(f'{robot} never {what} within {timeout_s} s; mover:\n'
                             f'{self.mover.output_tail(20)}')

    def wait_event(self, kind: str, since: dict, robot: str, after: float, wanted, timeout_s: float,
                   what: str) -> float:
        """The receive time of the first ``kind`` event (feedback, modes) at or after ``after`` in
        which ``wanted(state of robot)`` holds; waits for it up to ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            t = first_state(self.events(kind, since), robot, after, wanted)
            if t is not None:
                return t
            time.sleep(0.05)
        raise AssertionError(f'{robot} not {what} in the {kind} within {timeout_s} s of '
                             f'{after:.2f}:\n{self.mover.output_tail(10)}')

    def send(self, goals: dict[str, list[float]], timeout_s: float = 150.0,
             fresh: list[str] | None = None) -> None:
        """A FleetMove of every robot to ``goals``; ``fresh``: the robots whose ground truth the
        mover waits for after the result (default every robot)."""
        new_collision_lines()
        request = {'goals': [goals[r] for r in self.robots], 'timeout_s': timeout_s}
        if fresh is not None:
            request['fresh'] = fresh
        self.mover.send(json.dumps(request) + '\n')

    def result(self, since: dict, timeout_s: float = 170.0) -> dict:
        return json.loads(self.mover.wait_for_line(r'^result (.*)', timeout_s,
                                                   start=since['mover']).group(1))


# Judging on ground truth ---------------------------------------------------------------------

def plans_before(d: Deployment, since: dict, t: float) -> dict[str, list[tuple[int, int]]]:
    """Each robot's plan as the fleet last published it before time ``t``."""
    plans = {}
    for at, (name, *cells) in d.events('plan', since):
        if at < t:
            plans[name] = [tuple(int(v) for v in c.split(',')) for c in cells]
    assert set(plans) == set(d.robots), f'no plan of {set(d.robots) - set(plans)} before {t}'
    return plans


def completed_on_truth(actions, track, until: float) -> int:
    """How many of ``actions`` the robot had completed on ground truth by ``until``."""
    k = 0
    for t, x, y in track:
        if t > until:
            break
        if k < len(actions) and math.dist((x, y), centre(actions[k].goal)) < REACHED_M:
            k += 1
    return k


def authority(plans, tracks, robot: str, at: float) -> list[tuple[int, int]]:
    """The cells ``robot`` may occupy from time ``at`` on without word from the fleet: its plan up to
    its first action that waits for another robot's action not complete on ground truth by ``at``.
    What the fleet had cleared is within this (the fleet's view of the others lags the truth)."""
    robots = list(tracks)
    graph = DependencyGraph.from_paths([plans[r] for r in robots])
    done = [completed_on_truth(graph.actions[i], tracks[r], at) for i, r in enumerate(robots)]
    i = robots.index(robot)
    h = done[i]
    while h < len(graph.actions[i]) and all(k < done[o] for o, k in graph.depends_on[i][h]):
        h += 1
    return [graph.starts[i]] + [a.goal for a in graph.actions[i][:h]]


def adg_violations(plans, tracks, until: float) -> list[str]:
    """Entries into a cell, on ground truth before ``until``, while a robot the plan has leave it
    earlier had not yet left it (entered its next cell)."""
    robots = list(tracks)
    graph = DependencyGraph.from_paths([plans[r] for r in robots])
    entered = []
    for i, r in enumerate(robots):
        times, k = [], 0
        for t, x, y in tracks[r]:
            if t > until:
                break
            if k < len(graph.actions[i]) and cell_of(x, y) == graph.actions[i][k].goal:
                times.append(t)
                k += 1
        entered.append(times)
    out = []
    for j, per in enumerate(graph.depends_on):
        for l, deps in enumerate(per):
            if l >= len(entered[j]):
                continue
            for o, k in deps:
                if k >= len(entered[o]) or entered[o][k] > entered[j][l]:
                    out.append(f'{robots[j]} entered {graph.actions[j][l].goal} at '
                               f'{entered[j][l]:.2f} before {robots[o]} left it')
    return out


def closest_and_shared(tracks) -> tuple[float, list[str]]:
    """The closest two true centres came, and the times two robots were in one cell (each sample of
    one robot against the other's latest sample received before it), over every pair of robots."""
    robots = list(tracks)
    closest, shared = math.inf, []
    for ia, ra in enumerate(robots):
        for rb in robots[ia + 1:]:
            b = tracks[rb]
            times_b = [t for t, _, _ in b]
            for t, x, y in tracks[ra]:
                j = bisect.bisect_right(times_b, t) - 1
                if j < 0:
                    continue
                _, bx, by = b[j]
                closest = min(closest, math.hypot(x - bx, y - by))
                if cell_of(x, y) == cell_of(bx, by):
                    shared.append(f'{t:.2f}: {ra} and {rb} both in {cell_of(x, y)}')
    return closest, shared


def outside(track, cells, t0: float, t1: float) -> list[str]:
    allowed = set(cells)
    return [f'{t:.2f}: ({x:.3f}, {y:.3f}) in {cell_of(x, y)}' for t, x, y in track
            if t0 <= t <= t1 and cell_of(x, y) not in allowed]


def first_state(events, robot: str, after: float, wanted) -> float | None:
    for t, fields in events:
        states = dict(f.split('=', 1) for f in fields)
        if t >= after and robot in states and wanted(states[robot]):
            return t
    return None


def assert_safe(tracks) -> float:
    closest, shared = closest_and_shared(tracks)
    assert closest > COLLISION_M, f'true centres {closest:.3f} m apart (collision below {COLLISION_M})'
    assert shared == [], shared[:5]
    assert new_collision_lines() == []
    return closest


def assert_arrived(answer: dict, goals: dict, robots) -> None:
    for robot in robots:
        tx, ty, _ = answer['truth'][robot]
        x, y, _ = goals[robot]
        assert math.hypot(tx - x, ty - y) < 0.03, (robot, answer['truth'][robot], (x, y))


def blackout(d: Deployment, robot: str) -> float:
    t0 = time.monotonic()
    d.island.set_profile(robot, PROFILES['blackout'])
    return t0


def restore(d: Deployment, robot: str) -> float:
    """The robot's link back to the deployment's base profile."""
    t1 = time.monotonic()
    d.island.set_profile(robot, d.base)
    return t1
