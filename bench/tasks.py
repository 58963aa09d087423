"""Task allocation: the fleet's allocator (omnifleet_core.fleet.tasks.TaskAllocator) against the obvious
baseline (the first idle robot takes the oldest task), on the fleet's default warehouse map.

A discrete simulation without ROS: each step a robot moves to a 4-neighbour cell or waits, moved by the
lifelong planner (omnifleet_core.planning.lifelong.LifelongPlanner, PIBT: no two robots in a cell, no
swaps), towards its task's pick-up, then its drop-off; a task is loaded when its robot stands on the
pick-up cell and delivered when it stands on the drop-off cell. Tasks arrive at random (Poisson, a
fixed seed) on random distinct free cells, 10 % of them at priority 50 (the others 0); the allocation
runs every step with the same queue (omnifleet_core.fleet.tasks.TaskQueue) as the ROS dispatcher. Pair
tasks are not simulated (docking is not modelled here).

    python3 bench/tasks.py [--quick] [--steps 2000] [--seeds 2]

Writes the section ``tasks`` of bench/RESULTS.md (not with --quick).
"""
from __future__ import annotations

import argparse
import os
import platform
import random
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'omnifleet_core'))

from omnifleet_core.fleet.scenario import DEFAULT_MAP  # noqa: E402
from omnifleet_core.fleet.tasks import (BaselineAllocator, RobotView, TaskAllocator,  # noqa: E402
                                        TaskQueue, TaskSpec, TaskState, travel_remaining)
from omnifleet_core.planning import load_map  # noqa: E402
from omnifleet_core.planning.distance import DistanceCache  # noqa: E402
from omnifleet_core.planning.lifelong import LifelongPlanner  # noqa: E402

HIGH = 50


@dataclass
class Run:
    allocator: str
    robots: int
    rate: float
    seed: int
    delivered: int
    arrived: int
    latency: list            # queued -> delivered [steps], every delivered task
    latency_high: list       # the same, priority 50
    empty_cells: float       # mean cells travelled to the pick-up per delivered task
    alloc_ms_max: float


def simulate(fits, cache, allocator_name: str, n_robots: int, rate: float, steps: int, seed: int) -> Run:
    rng = random.Random(seed)
    free_cells = [fits.cell_of(i) for i in range(fits.width * fits.height)
                  if fits.is_free(fits.cell_of(i))]
    starts = rng.sample(free_cells, n_robots)
    names = [f'r{i}' for i in range(n_robots)]
    pos = dict(zip(names, starts))
    allocator = TaskAllocator(fits, cache) if allocator_name == 'nearest' else BaselineAllocator()
    planner = LifelongPlanner(fits, cache, seed=seed)
    queue = TaskQueue(history=10)
    robot_task: dict[str, str] = {}
    latency, latency_high, empty = [], [], []
    travelled: dict[str, int] = {}
    arrived = 0
    alloc_max = 0.0
    for step in range(steps):
        # arrivals (Poisson, from the seeded generator)
        for _ in range(_poisson(rng, rate)):
            pick, drop = rng.sample(free_cells, 2)
            prio = HIGH if rng.random() < 0.1 else 0
            spec = TaskSpec(fits.cell_to_world(pick) + (0.0,), fits.cell_to_world(drop) + (0.0,),
                            priority=prio)
            queue.add(f't{arrived}', spec, pick, drop, float(step))
            arrived += 1
        # allocation
        views = []
        for n in names:
            tid = robot_task.get(n)
            if tid is None:
                views.append(RobotView(n, pos[n], True))
            else:
                t = queue.get(tid)
                views.append(RobotView(n, pos[n], False, t.dropoff_cell,
                                       travel_remaining(cache, fits, t, pos[n])))
        t0 = time.perf_counter()
        plan = allocator.allocate(queue, views, float(step))
        alloc_max = max(alloc_max, time.perf_counter() - t0)
        queue.reserve(plan.reserve, float(step))
        for tid, robots in plan.start.items():
            queue.assign(tid, robots, float(step))
            queue.start(tid, float(step))
            robot_task[robots[0]] = tid
            travelled[tid] = 0
        # goals and one step of motion
        goals = []
        for n in names:
            tid = robot_task.get(n)
            if tid is None:
                goals.append(None)
                continue
            t = queue.get(tid)
            goals.append(t.pickup_cell if t.state is TaskState.TO_PICKUP else t.dropoff_cell)
        nxt = planner.step([pos[n] for n in names], goals)
        for n, cell in zip(names, nxt):
            tid = robot_task.get(n)
            if tid is not None and cell != pos[n] and queue.get(tid).state is TaskState.TO_PICKUP:
                travelled[tid] += 1
            pos[n] = cell
        # progress on the new cells
        for n in names:
            tid = robot_task.get(n)
            if tid is None:
                continue
            t = queue.get(tid)
            if t.state is TaskState.TO_PICKUP and pos[n] == t.pickup_cell:
                queue.advance(tid, TaskState.LOADED, step + 1.0)
                queue.advance(tid, TaskState.TO_DROPOFF, step + 1.0)
            if t.state is TaskState.TO_DROPOFF and pos[n] == t.dropoff_cell:
                queue.advance(tid, TaskState.DELIVERED, step + 1.0)
                latency.append(t.ended_s - t.accepted_s)
                if t.priority == HIGH:
                    latency_high.append(t.ended_s - t.accepted_s)
                empty.append(travelled.pop(tid))
                del robot_task[n]
    return Run(allocator_name, n_robots, rate, seed, queue.counts[TaskState.DELIVERED], arrived,
               latency, latency_high, statistics.fmean(empty) if empty else 0.0, alloc_max * 1e3)


def _poisson(rng: random.Random, lam: float) -> int:
    """A Poisson draw (Knuth), enough for the small rates here."""
    import math
    limit, k, p = math.exp(-lam), 0, 1.0
    while True:
        p *= rng.random()
        if p <= limit:
            return k
        k += 1


def _p(values, q):
    if not values:
        return float('nan')
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='300 steps, 1 seed, print only')
    parser.add_argument('--steps', type=int, default=2000)
    parser.add_argument('--seeds', type=int, default=2)
    args = parser.parse_args(argv)
    steps, seeds = (300, 1) if args.quick else (args.steps, args.seeds)
    fits = load_map(DEFAULT_MAP).inflated(0.15)
    cache = DistanceCache(fits)
    # (robots, arrivals per step): a load the fleet keeps up with, and one it cannot (saturated)
    cases = [(8, 0.15), (8, 0.5), (20, 0.4), (20, 1.0)]
    load_before = os.getloadavg()
    t0 = time.monotonic()
    rows = []
    for robots, rate in cases:
        per = {}
        for name in ('baseline', 'nearest'):
            runs = [simulate(fits, cache, name, robots, rate, steps, seed) for seed in range(seeds)]
            per[name] = runs
            lat = [x for r in runs for x in r.latency]
            lat_hi = [x for r in runs for x in r.latency_high]
            row = (robots, rate, name, sum(r.delivered for r in runs) / (steps * seeds),
                   sum(r.arrived for r in runs) / (steps * seeds), statistics.fmean(lat) if lat else 0,
                   _p(lat, 0.95), statistics.fmean(lat_hi) if lat_hi else 0,
                   statistics.fmean(r.empty_cells for r in runs), max(r.alloc_ms_max for r in runs))
            rows.append(row)
            print(f'N={robots:2d} rate={rate:.2f} {name:8s}: {row[3]:.3f} delivered/step (arrivals '
                  f'{row[4]:.3f}), latency mean {row[5]:.0f} p95 {row[6]:.0f} steps, priority-50 mean '
                  f'{row[7]:.0f}, empty travel {row[8]:.1f} cells/task, allocation max {row[9]:.1f} ms',
                  flush=True)
    elapsed = time.monotonic() - t0
    if args.quick:
        return 0
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _results import write_section
    load_now = os.getloadavg()
    lines = ['| robots | arrivals / step | allocator | delivered / step | latency mean [steps] | '
             'latency p95 | priority-50 latency mean | empty travel [cells / task] | allocation worst [ms] |',
             '| --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in rows:
        lines.append(f'| {r[0]} | {r[4]:.3f} ({r[1]:g} asked) | {r[2]} | {r[3]:.3f} | {r[5]:.0f} | '
                     f'{r[6]:.0f} | {r[7]:.0f} | {r[8]:.1f} | {r[9]:.1f} |')
    ratios = []
    for i in range(0, len(rows), 2):
        b, n = rows[i], rows[i + 1]
        ratios.append(f'- N = {b[0]}, {b[1]:g} arrivals/step: nearest delivers {n[3] / b[3]:.2f} x the '
                      f'baseline\'s rate, mean latency {n[5] / b[5]:.2f} x, empty travel {n[8] / b[8]:.2f} x')
    text = (f'## tasks: task allocation, nearest (with reservations and priorities) vs the baseline\n\n'
            f'Command: `. scripts/env.sh && python3 bench/tasks.py` ({steps} steps, seeds 0..{seeds - 1} '
            f'per row, summed). The fleet\'s default warehouse map (25 x 13 cells), robots on random free '
            f'cells, tasks arriving at random (Poisson) on random free cells, 10 % at priority 50; one '
            f'step = one cell of travel or a wait, moved collision-free by the lifelong PIBT planner. '
            f'baseline = the first idle robot takes the oldest task; nearest = omnifleet_core.fleet.tasks.'
            f'TaskAllocator (optimal matching by distance from where each robot will be free, priorities '
            f'first, reservations remade every step). Latency = queued to delivered; empty travel = cells '
            f'driven to the pick-up. Ran {elapsed:.0f} s wall on {platform.machine()} with '
            f'{os.cpu_count()} cores, load average {load_before[0]:.1f} at the start and '
            f'{load_now[0]:.1f} at the end.\n\n' + '\n'.join(lines) + '\n\n' + '\n'.join(ratios) + '\n')
    write_section('tasks', text)
    print('wrote bench/RESULTS.md section tasks')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
