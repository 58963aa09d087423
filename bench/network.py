"""The split deployment under each network profile of the island (docs/network.md), judged on the
simulators' ground truth.

One namespace for the fleet (``omnifleet launch --role fleet``), one per robot (``--role robot``),
real processes, DDS over the island's interfaces (test/island_deployment.py, the same deployment and
judges as test/test_island_faults.py). Every robot moves between the top aisle and the aisle below
(FleetMove of all of them, paths crossing, some waiting), once per run:

- ``clean``, ``loss5``, ``burst20``, ``delay50``: the profile on every robot's link (its WiFi; the
  fleet's link stays clean, as a wired central computer's) for the whole move.
- ``blackout 2 s``: one robot's link dark for 2 s once it has left its start (a different robot
  each repetition).
- ``blackout 30 s``: one robot's link dark for 30 s mid-path (the move ends without it; the link
  then returns and a new FleetMove of every robot completes the layout).
- ``no_multicast``: a second deployment started with multicast dropped on every link, discovery
  by static peers only (the fleet host lists the robots' addresses).

Per run: mission success (SUCCEEDED and every robot within 3 cm of its goal on ground truth; for
the 30 s blackout: every other robot arrived and the dark one named), the completion time against
the clean move in the same direction, and for a blackout the time to stop (the dark robot's true
speed below 2 cm/s, from t0 = the link going dark), whether it stayed within its movement authority,
the time to report (the first FleetMove feedback or /fleet/robot_modes naming it unresponsive) and
the rediscovery time (the first naming it otherwise after the link returned). Messages lost per
topic: counters on both sides of the switch (test/island_count.py, reliable depth 100) read at the
same moments before and after the move: each robot's odom and ground truth (robot -> fleet), its
plan and /fleet/robot_modes (fleet -> robot); and the frames the switch dropped.

    python3 bench/network.py [--robots 4] [--blackouts 3] [--profiles burst20,...] [--no-write]

Needs root (network namespaces). Writes the section ``network`` of bench/RESULTS.md (only when every
profile ran: ``--profiles`` runs some of them, in the order above, and prints their rows).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'bench'))
sys.path.insert(0, str(ROOT / 'test'))

from _results import write_section  # noqa: E402
from island_deployment import (Deployment, authority, cell, closest_and_shared, common_args,  # noqa: E402
                               first_state, outside, plans_before, stop_together)
from omnifleet_ros.network_island import PROFILES, Island, available  # noqa: E402
from omnifleet_ros.testing import new_collision_lines, ros_env, unique_domain_id  # noqa: E402

COUNTER = str(ROOT / 'test' / 'island_count.py')
STOPPED_MPS = 0.02
# The fleet planner's log lines about its robots' liveness and its goals' ends (printed per move).
SUPERVISION = re.compile(r'unresponsive|responsive again|answered|sent again|fleet goal (done|ended)|'
                         r're-planned')
ARRIVED_M = 0.03


def layouts(n: int) -> dict[str, dict[str, list[float]]]:
    """The top aisle (robot1 at (0,0), the others along +x) and the aisle below in reverse order,
    as test/test_split_launch.py moves them."""
    names = [f'robot{i}' for i in range(1, n + 1)]
    return {'start': {r: cell(i, 0) for i, r in enumerate(names)},
            'below': {r: cell(n - 1 - i, 2, math.pi / 2) for i, r in enumerate(names)}}


class Counters:
    """One message counter per namespace; ``read()`` asks all at once."""

    def __init__(self, d: Deployment, robot_env: dict | None = None):
        self.d = d
        robots = d.robots
        up = [f'/{r}/{t}' for r in robots for t in ('odom', 'ground_truth')]
        self.procs = {'fleet': d.island.run('fleet', [sys.executable, COUNTER, ','.join(
            up + ['/fleet/robot_modes'] + [f'/{r}/plan' for r in robots])], d.fleet_env,
            name='fleet:count', stdin=True)}
        for r in robots:
            self.procs[r] = d.island.run(r, [sys.executable, COUNTER, ','.join(
                [f'/{r}/odom', f'/{r}/ground_truth', '/fleet/robot_modes', f'/{r}/plan'])],
                {**d.env, **(robot_env or {})}, name=f'{r}:count', stdin=True)

    def wait_ready(self, timeout_s: float = 300.0) -> None:
        for p in self.procs.values():
            p.wait_for_line(r'^ready$', timeout_s)

    def read(self) -> dict[str, dict[str, int]]:
        marks = {h: len(p.lines) for h, p in self.procs.items()}
        for p in self.procs.values():
            p.send('count\n')
        return {h: json.loads(p.wait_for_line(r'^counts \S+ (.*)', 30, start=marks[h]).group(1))
                for h, p in self.procs.items()}

    def stop(self) -> None:
        stop_together(list(self.procs.values()))


def lost(before: dict, after: dict, robots: list[str]) -> dict[str, tuple[int, int]]:
    """Per topic kind: (sent, received) over the links between the two readings."""
    def delta(host, topic):
        return after[host][topic] - before[host][topic]
    out = {}
    for kind in ('odom', 'ground_truth'):                       # robot -> fleet
        out[kind] = (sum(delta(r, f'/{r}/{kind}') for r in robots),
                     sum(delta('fleet', f'/{r}/{kind}') for r in robots))
    out['plan'] = (sum(delta('fleet', f'/{r}/plan') for r in robots),      # fleet -> robot
                   sum(delta(r, f'/{r}/plan') for r in robots))
    out['robot_modes'] = (delta('fleet', '/fleet/robot_modes') * len(robots),
                          sum(delta(r, '/fleet/robot_modes') for r in robots))
    return out


def switch_dropped(before: dict, after: dict) -> int:
    return sum(after[h][k] - before[h][k] for h in after
               for k in ('lost_up', 'lost_down', 'blacked_out', 'multicast_blocked'))


def arrived(answer: dict, goals: dict, robots) -> bool:
    truth = answer.get('truth') or {}
    return all(r in truth and math.hypot(truth[r][0] - goals[r][0], truth[r][1] - goals[r][1])
               < ARRIVED_M for r in robots)


def stop_time(track, t0: float, t1: float) -> float | None:
    """Seconds from ``t0`` until the true speed stays below STOPPED_MPS (over 0.3 s windows) up to
    ``t1``; None if it was still moving at ``t1``."""
    samples = [(t, x, y) for t, x, y in track if t0 - 0.5 <= t <= t1]
    for i, (t, x, y) in enumerate(samples):
        if t < t0:
            continue
        later = [(tt, xx, yy) for tt, xx, yy in samples[i:] if tt <= t1]
        if later and later[-1][0] - t < 0.3:
            return None
        if all(math.hypot(xx - x, yy - y) <= STOPPED_MPS * max(tt - t, 0.3)
               for tt, xx, yy in later):
            return t - t0
    return None


def events(d: Deployment, since: dict) -> list:
    return sorted(d.events('feedback', since) + d.events('modes', since))


class Bench:
    def __init__(self, d: Deployment, counters: Counters, n: int):
        self.d, self.counters, self.n = d, counters, n
        self.layouts = layouts(n)
        self.at = 'start'
        self.clean_s: dict[str, float] = {}
        self.rows: list[dict] = []

    def move(self, profile: str, hosts_profile: str | None = None, victim: str | None = None,
             dark_s: float = 0.0) -> dict:
        d = self.d
        target = 'below' if self.at == 'start' else 'start'
        goals = self.layouts[target]
        if hosts_profile:                   # the robots' (WiFi) links; the fleet's is wired
            for h in d.robots:
                d.island.set_profile(h, PROFILES[hosts_profile])
        counts0, stats0 = self.counters.read(), d.island.stats()
        since = d.marks()
        log0 = {h: len(p.lines) for h, p in d.launchers.items()}
        new_collision_lines()
        d.send(goals, fresh=[r for r in d.robots if r != victim] if dark_s >= 30 else None)
        row: dict = {'profile': profile, 'direction': target, 'victim': victim, 'n_robots': self.n}
        t0 = t1 = None
        if victim:
            start = self.layouts[self.at][victim]
            d.wait_truth(victim, since, lambda x, y: math.hypot(x - start[0], y - start[1]) > 0.3,
                         90, 'left its start')
            t0 = time.monotonic()
            d.island.set_profile(victim, PROFILES['blackout'])
            if dark_s < 30:
                time.sleep(max(0.0, t0 + dark_s - time.monotonic()))
                t1 = time.monotonic()
                d.island.set_profile(victim, PROFILES['clean'])
        answer = d.result(since, timeout_s=200)
        if victim and t1 is None:
            time.sleep(max(0.0, t0 + dark_s - time.monotonic()))
            t1 = time.monotonic()
            d.island.set_profile(victim, PROFILES['clean'])
        if hosts_profile:
            for h in d.robots:
                d.island.set_profile(h, PROFILES['clean'])
        counts1, stats1 = self.counters.read(), d.island.stats()
        tracks = {r: d.truth(r, since) for r in d.robots}
        closest, shared = closest_and_shared(tracks)
        collisions = new_collision_lines()
        ok = answer.get('status') == 4 and answer.get('error_code') == 0 and arrived(
            answer, goals, d.robots)
        # Where the robots truly were at the end (also when no result came).
        row['arrived_on_truth'] = sum(
            bool(tracks[r]) and math.hypot(tracks[r][-1][1] - goals[r][0],
                                           tracks[r][-1][2] - goals[r][1]) < ARRIVED_M
            for r in d.robots)
        if not ok:
            print(f'[network] {profile} did not succeed: {json.dumps(answer)[:800]}\n'
                  f'{d.mover.output_tail(25)}', flush=True)
            for r in d.robots:          # what the robots that did not arrive logged meanwhile
                if tracks[r] and math.hypot(tracks[r][-1][1] - goals[r][0],
                                            tracks[r][-1][2] - goals[r][1]) >= ARRIVED_M:
                    print(f'[network] {r}\'s launcher during the move:\n  ' + '\n  '.join(
                        d.launchers[r].lines[log0[r]:][-60:]), flush=True)
        if collisions:
            print('[network] collision lines:\n  ' + '\n  '.join(collisions), flush=True)
        row.update(seconds=answer.get('seconds'), closest_m=closest, shared=len(shared),
                   collisions=len(collisions), lost=lost(counts0, counts1, d.robots),
                   dropped=switch_dropped(stats0, stats1), answer_error=answer.get('error_msg'))
        if victim:
            ev = events(d, since)
            reported = first_state(ev, victim, t0, lambda s: s == 'unresponsive')
            back = None
            if reported is not None:
                deadline = time.monotonic() + 30
                while back is None and time.monotonic() < deadline:
                    back = first_state(events(d, since), victim, max(t1, reported),
                                       lambda s: s != 'unresponsive')
                    if back is None:
                        time.sleep(0.2)
            plans = plans_before(d, since, t0)
            cleared = authority(plans, tracks, victim, t0)
            row.update(stop_s=stop_time(tracks[victim], t0, t1), dark_s=round(t1 - t0, 1),
                       within=outside(tracks[victim], cleared, t0, t1) == [],
                       report_s=None if reported is None else reported - t0,
                       rediscovery_s=None if back is None else back - t1)
            if dark_s >= 30:
                others = [r for r in d.robots if r != victim]
                ok = (answer.get('error_code') == 4 and victim in (answer.get('error_msg') or '')
                      and arrived(answer, goals, others))
        row['success'] = ok
        self.at = target
        if profile == 'clean':
            self.clean_s[target] = answer.get('seconds')
        row['vs_clean'] = (row['seconds'] / self.clean_s[target]
                           if row['seconds'] and self.clean_s.get(target) else None)
        print(f'[network] {profile}: ' + json.dumps({k: v for k, v in row.items() if k != 'lost'})
              + f' lost {row["lost"]}', flush=True)
        supervision = [line for line in d.launchers['fleet'].lines[log0['fleet']:]
                       if SUPERVISION.search(line)]
        print(f'[network] {profile}: the fleet planner\'s supervision lines during the move '
              f'({len(supervision)}):\n  ' + '\n  '.join(supervision[:100]), flush=True)
        self.rows.append(row)
        return row

    def recover(self, label: str) -> dict:
        """A FleetMove of every robot to the layout the last move aimed at (after a long blackout)."""
        d = self.d
        goals = self.layouts[self.at]
        since = d.marks()
        new_collision_lines()
        d.send(goals)
        answer = d.result(since, timeout_s=200)
        tracks = {r: d.truth(r, since) for r in d.robots}
        closest, shared = closest_and_shared(tracks)
        row = {'profile': label, 'success': answer.get('status') == 4 and answer.get('error_code') == 0
               and arrived(answer, goals, d.robots), 'seconds': answer.get('seconds'),
               'closest_m': closest, 'shared': len(shared), 'collisions': len(new_collision_lines())}
        print(f'[network] {label}: {json.dumps(row)}', flush=True)
        return row


def start(island: Island, env: dict, n: int, fleet_env: dict | None = None,
          robot_env: dict | None = None) -> tuple[Deployment, 'Counters', float]:
    # Under a loaded machine discovery across the island takes longer than a launcher's default 60 s.
    d = Deployment(island, env, [f'robot{i}' for i in range(1, n + 1)],
                   common_args(n) + ['--ready-timeout', '240'], fleet_env)
    d.ready_s = 300.0
    began = time.monotonic()
    # The counters start with the deployment: at load 25, counters that joined the running
    # deployment of 4 robots did not discover the robots' publishers within 180 s.
    counters = Counters(d, robot_env)
    d.start_robots()
    d.start_fleet()
    counters.wait_ready()
    return d, counters, time.monotonic() - began


def fmt(v, spec: str = '.2f', none: str = '-') -> str:
    return none if v is None else format(v, spec)


def spread(values) -> str:
    vs = [v for v in values if v is not None]
    if not vs:
        return '-'
    return f'{statistics.median(vs):.2f} / {max(vs):.2f}' if len(vs) > 1 else f'{vs[0]:.2f}'


def loss_text(rows, kind: str) -> str:
    sent = sum(r['lost'][kind][0] for r in rows)
    got = sum(r['lost'][kind][1] for r in rows)
    if sent <= 0:
        return '-'
    gone = max(0, sent - got)        # (a few more received than sent: in flight at a reading)
    return f'{gone} of {sent} ({100.0 * gone / sent:.1f} %)'


def report(rows: list[dict], extra: list[dict], n: int, load: tuple, startup: dict, cmd: str) -> str:
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r['profile'], []).append(r)
    lines = [
        f'{n} robots, each in its own namespace, the fleet in another (test/island_deployment.py: '
        '`omnifleet launch --role robot` / `--role fleet`, `--localization odom --noise ideal`), DDS '
        'over the island switch. A profile applies to every robot\'s link (its WiFi) and not to the '
        'fleet\'s (wired), so each frame between the fleet and a robot crosses one impaired link. '
        'Each run is one FleetMove of every robot between the top aisle and the aisle below '
        '(docstring of bench/network.py); a move that got no result within 150 s is a failure, '
        'and "arrived" counts the robots within 3 cm of their goals on ground truth at its end. '
        'The 30 s blackout succeeds when the goal ends naming the dark robot unresponsive and '
        'every other robot arrives (the dark one stops at the end of its authority).',
        '',
        f'    {cmd}',
        '',
        f'Load average (1, 5, 15 min) before: {load[0]}; after: {load[1]} (2 cores, shared with '
        'other work). Deployment up (every role ready, probes and counters) in '
        + ', '.join(f'{k} {v:.1f} s' for k, v in startup.items()) + '.',
        '',
        '| profile | runs | mission success (arrived) | completion s (vs clean, same direction) | time to stop '
        'p50 / max s | within authority | time to report p50 / max s | rediscovery p50 / max s | '
        'closest m | frames dropped by the switch |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for name, rs in groups.items():
        ok = sum(bool(r['success']) for r in rs)
        there = sum(r.get('arrived_on_truth', 0) for r in rs)
        secs = ', '.join(f'{fmt(r["seconds"], ".1f")} ({fmt(r["vs_clean"], ".2f")}x)' for r in rs)
        stops = [r.get('stop_s') for r in rs if 'stop_s' in r]
        stop = '-' if not stops else (spread(stops) + (f' ({sum(s is None for s in stops)} still '
                                                       'moving in its authority when the link '
                                                       'returned)' if any(s is None for s in stops)
                                                       else ''))
        within = '-' if 'within' not in rs[0] else f'{sum(r["within"] for r in rs)} of {len(rs)}'
        lines.append(
            f'| {name} | {len(rs)} | {ok} of {len(rs)} ({there} of {len(rs) * rs[0]["n_robots"]}) | {secs} | {stop} | {within} | '
            f'{spread(r.get("report_s") for r in rs)} | {spread(r.get("rediscovery_s") for r in rs)} | '
            f'{min(r["closest_m"] for r in rs):.3f} | {sum(r["dropped"] for r in rs)} |')
    lines += ['', 'Collisions on ground truth (centres closer than 0.30 m, two robots in one cell, or '
              'a collision line from a simulator or the fleet\'s contact watch) in every run: '
              f'{sum(r["collisions"] + r["shared"] + (r["closest_m"] <= 0.30) for r in rows + extra)}.',
              '']
    for r in extra:
        lines.append(f'- {r["profile"]}: {"succeeded" if r["success"] else "FAILED"} in '
                     f'{fmt(r["seconds"], ".1f")} s, closest {r["closest_m"]:.3f} m.')
    lines += ['', 'Messages lost per topic (sent as counted next to the publisher, received as '
              'counted across the switch, reliable readers of depth 100, read together before and '
              'after each run; a count in flight at a reading shifts both readings alike):', '',
              '| profile | odom (robot -> fleet) | ground_truth (robot -> fleet) | plan (fleet -> '
              'robot) | robot_modes (fleet -> robot) |', '| --- | --- | --- | --- | --- |']
    for name, rs in groups.items():
        lines.append(f'| {name} | ' + ' | '.join(loss_text(rs, k) for k in
                                                 ('odom', 'ground_truth', 'plan', 'robot_modes')) + ' |')
    return '\n'.join(lines)


def first_deployment(n: int, runs: list[str], blackouts: int, extra: list, startup: dict):
    """The deployment with multicast discovery: the runs asked for, in the docstring's order.
    Returns its rows and its clean moves' times."""
    robots = [f'robot{i}' for i in range(1, n + 1)]
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    with Island(['fleet', *robots]) as island:
        d, counters, startup['multicast'] = start(island, env, n)
        try:
            bench = Bench(d, counters, n)
            if 'clean' in runs:
                bench.move('clean')
                bench.move('clean')
            for profile in ('loss5', 'burst20', 'delay50'):
                if profile in runs:
                    bench.move(profile, hosts_profile=profile)
            if 'blackout2' in runs:
                for k in range(blackouts):
                    bench.move('blackout 2 s', victim=robots[k % n], dark_s=2.0)
            if 'blackout30' in runs:
                bench.move('blackout 30 s', victim=robots[-1], dark_s=30.0)
                extra.append(bench.recover('after the 30 s blackout, a FleetMove of every robot'))
            return bench.rows, bench.clean_s
        finally:
            counters.stop()
            d.stop()


def no_multicast_deployment(n: int, clean_s: dict, startup: dict) -> list[dict]:
    """A second deployment, started with multicast dropped on every link (static peers)."""
    robots = [f'robot{i}' for i in range(1, n + 1)]
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    with Island(['fleet', *robots]) as island:
        for host in island.hosts:
            island.set_profile(host, PROFILES['no_multicast'])
        peers = {'ROS_STATIC_PEERS': ';'.join(island.address(r) for r in robots)}
        # (the counters in the robots' namespaces may take participant ids beyond those a static
        # peer is asked at: they list the fleet's address)
        d, counters, startup['no_multicast (static peers)'] = start(
            island, env, n, fleet_env=peers, robot_env={'ROS_STATIC_PEERS': island.address('fleet')})
        try:
            bench = Bench(d, counters, n)
            bench.clean_s = dict(clean_s)       # the first deployment's clean moves
            bench.move('no_multicast')
            return bench.rows
        finally:
            counters.stop()
            d.stop()


RUNS = ('clean', 'loss5', 'burst20', 'delay50', 'blackout2', 'blackout30', 'no_multicast')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', type=int, default=4)
    parser.add_argument('--blackouts', type=int, default=3, help='2 s blackouts (default 3)')
    parser.add_argument('--profiles', default=','.join(RUNS),
                        help=f'comma-separated, of {", ".join(RUNS)} (default: all; a subset does '
                             f'not write bench/RESULTS.md)')
    parser.add_argument('--no-write', action='store_true', help='do not write bench/RESULTS.md')
    args = parser.parse_args()
    if args.robots < 2:
        parser.error('--robots: at least 2')
    if args.blackouts < 1:
        parser.error('--blackouts: at least 1')
    runs = [r for r in args.profiles.split(',') if r]
    unknown = [r for r in runs if r not in RUNS]
    if unknown or not runs:
        parser.error(f'--profiles: unknown {", ".join(unknown) or "(none given)"}; known: '
                     f'{", ".join(RUNS)}')
    every = set(runs) == set(RUNS)
    why = available()
    if why is not None:
        print(f'network: no island here: {why}', file=sys.stderr)
        return 2
    load0 = os.getloadavg()
    n = args.robots
    rows, extra, startup, clean_s = [], [], {}, {}
    if set(runs) - {'no_multicast'}:
        rows, clean_s = first_deployment(n, runs, args.blackouts, extra, startup)
    if 'no_multicast' in runs:
        rows = rows + no_multicast_deployment(n, clean_s, startup)
    load1 = os.getloadavg()
    text = report(rows, extra, n, (' '.join(f'{v:.1f}' for v in load0),
                                   ' '.join(f'{v:.1f}' for v in load1)), startup,
                  'python3 bench/network.py' + (f' --robots {n}' if n != 4 else '')
                  + (f' --blackouts {args.blackouts}' if args.blackouts != 3 else '')
                  + ('' if every else f' --profiles {",".join(runs)}'))
    print(text)
    if not args.no_write and every:
        write_section('network', '## network: the split deployment under each network profile\n\n'
                      + text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
