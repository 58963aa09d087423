"""A warehouse shift: a seeded stream of transport tasks, and the figures of a shift that ran (pure
Python, no ROS; ``scripts/demo --shift`` and ``bench/shift.py`` send the stream through /fleet/task).

The stream (:func:`task_stream`): tasks arrive as a Poisson process of ``rate_per_min`` over the shift,
each on cells a robot fits in (checked by omnifleet_core.fleet.tasks.check_task, the dispatcher's own
check), pick-up and drop-off apart by at least ``min_cells`` of travel. A share ``pair_share`` needs a
docked pair: their pick-up and drop-off lie in one horizontal aisle (the pair's long axis along it,
heading -pi/2, as the demo's carries), since a pair, three cells long, does not fit a cross aisle.

The figures (:func:`shift_figures`) of the tasks' records (:class:`TaskRecord`, what the client saw):
throughput per minute, latency (accepted -> delivered) percentiles, each robot's utilisation (the
share of the shift it served a task: from the feedback that named it on the way to a pick-up until the
task ended or was re-queued), the outcome of every accepted task, and the verdict: every accepted task
ended delivered, or failed with a reason.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import numpy as np

from omnifleet_core.planning import Grid
from omnifleet_core.planning.distance import DistanceCache

from .tasks import TaskSpec, check_task

PAIR_HEADING_RAD = -math.pi / 2      # robot_a faces -y: robot_b waits on +x, the pair lies along x


@dataclass(frozen=True)
class StreamTask:
    """One task of the stream: sent ``at_s`` seconds after the shift's start."""

    at_s: float
    spec: TaskSpec


def task_stream(fits: Grid, minutes: float, rate_per_min: float, seed: int, pair_share: float = 0.2,
                min_cells: int = 4, avoid: set = frozenset(), max_cells: int = 0,
                near: set = frozenset()) -> list[StreamTask]:
    """The shift's tasks in order of arrival (seeded: the same arguments give the same stream).
    ``fits``: the cells a robot fits in; ``avoid``: cells no task may use (e.g. parking).
    ``max_cells`` > 0: short errands, each pick-up within that many cells of travel of a cell of
    ``near`` (e.g. the robots' starts) and its drop-off within that many of the pick-up."""
    if not (math.isfinite(minutes) and minutes >= 0):
        raise ValueError(f'minutes: expected a finite number >= 0, got {minutes}')
    if not (math.isfinite(rate_per_min) and rate_per_min > 0):
        raise ValueError(f'rate_per_min: expected a finite number > 0, got {rate_per_min}')
    if not 0.0 <= pair_share <= 1.0:
        raise ValueError(f'pair_share: expected 0..1, got {pair_share}')
    rng = random.Random(seed)
    cache = DistanceCache(fits)
    cells = [c for c in (fits.cell_of(i) for i in range(fits.width * fits.height))
             if fits.is_free(c) and c not in avoid]
    aisles = {}
    for c in cells:                  # rows free from end to end: where a pair can carry
        aisles.setdefault(c[1], []).append(c)
    rows = [r for r, cs in aisles.items() if len(cs) == fits.width]
    if max_cells > 0 and near:
        reach = [cache.to(c) for c in near]
        cells = [c for c in cells if any(0 <= d[fits.index(c)] <= max_cells for d in reach)]
        aisles = {r: [c for c in cs if c in set(cells)] for r, cs in aisles.items()}
        rows = [r for r in rows if len(aisles[r]) > min_cells]
    if not cells:
        raise ValueError('fits: no free cell for a task')
    out, t, index = [], 0.0, 0
    while True:
        t += rng.expovariate(rate_per_min / 60.0)
        if t > minutes * 60.0:
            return out
        pair = bool(rows) and rng.random() < pair_share
        for _ in range(200):
            if pair:
                row = rng.choice(rows)
                pick, drop = rng.choice(aisles[row]), rng.choice(aisles[row])
                theta = PAIR_HEADING_RAD
            else:
                pick, drop = rng.choice(cells), rng.choice(cells)
                theta = 0.0
            travel = cache.to(drop)[fits.index(pick)]
            if travel < min_cells or (max_cells > 0 and travel > max_cells):
                continue
            (px, py), (dx, dy) = fits.cell_to_world(pick), fits.cell_to_world(drop)
            spec = TaskSpec((px, py, theta), (dx, dy, theta), 0, 0.0, pair,
                            f'{"pair" if pair else "task"}-{index:03d}')
            reason, _, _ = check_task(spec, fits, cache)
            if reason is None and (not pair or all(
                    c not in avoid for c in _pair_cells(pick, drop))):
                out.append(StreamTask(round(t, 3), spec))
                index += 1
                break


def _pair_cells(pick, drop):
    return [(pick[0] + 2, pick[1]), (drop[0] - 1, drop[1]), (drop[0] + 1, drop[1])]


@dataclass
class TaskRecord:
    """What the shift's client saw of one task; times in seconds from the shift's start."""

    name: str
    needs_pair: bool
    sent_s: float
    accepted: bool = False
    rejected_reason: str = ''
    accepted_s: float = -1.0
    state: str = ''                  # '' while open; delivered, failed, canceled
    error_msg: str = ''
    robots: list = field(default_factory=list)
    ended_s: float = -1.0
    attempts: int = 0
    # (robot, start, end) from the feedback: each robot served it from the first feedback naming it
    # in a state past 'assigned' until the task ended or went back to 'queued'
    busy: list = field(default_factory=list)
    pickup: tuple = ()               # (x, y, theta) as sent
    dropoff: tuple = ()


def busy_intervals(feedback: list, ended_s: float) -> list[tuple[str, float, float]]:
    """(robot, start, end) from a task's feedback [(t, state, robots)] in order, and its end time
    (< 0: not ended; the intervals still open are closed at the last feedback then)."""
    out, open_ = [], {}
    last_t = feedback[-1][0] if feedback else 0.0
    for t, state, robots in feedback:
        if state in ('to_pickup', 'loaded', 'to_dropoff'):
            for r in robots:
                open_.setdefault(r, t)
            for r in [r for r in open_ if r not in robots]:
                out.append((r, open_.pop(r), t))
        else:                                   # queued, assigned: nobody serves it
            for r in list(open_):
                out.append((r, open_.pop(r), t))
    end = ended_s if ended_s >= 0 else last_t
    out += [(r, s, max(s, end)) for r, s in open_.items()]
    return out


def _union_length(intervals: list[tuple[float, float]], lo: float, hi: float) -> float:
    total, cur = 0.0, None
    for s, e in sorted((max(lo, s), min(hi, e)) for s, e in intervals):
        if e <= s:
            continue
        if cur is None or s > cur[1]:
            if cur:
                total += cur[1] - cur[0]
            cur = [s, e]
        else:
            cur[1] = max(cur[1], e)
    if cur:
        total += cur[1] - cur[0]
    return total


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float('nan')


def shift_figures(records: list[TaskRecord], robots: list[str], shift_s: float) -> dict:
    """The shift's figures. ``shift_s``: how long tasks were sent [s]; the span counted for
    utilisation and throughput runs from 0 to the later of that and the last task's end."""
    accepted = [r for r in records if r.accepted]
    delivered = [r for r in accepted if r.state == 'delivered']
    failed = [r for r in accepted if r.state == 'failed']
    canceled = [r for r in accepted if r.state == 'canceled']
    open_ = [r for r in accepted if r.state not in ('delivered', 'failed', 'canceled')]
    no_reason = [r for r in failed if not r.error_msg.strip()]
    ends = [r.ended_s for r in accepted if r.ended_s >= 0]
    span = max([shift_s] + ends)
    minutes = max(1, math.ceil(span / 60.0 - 1e-9))
    per_minute = [0] * minutes
    for r in delivered:
        per_minute[min(minutes - 1, int(r.ended_s // 60.0))] += 1
    latency = sorted(r.ended_s - r.accepted_s for r in delivered)
    utilisation = {}
    for robot in robots:
        spans = [(s, e) for r in accepted for name, s, e in r.busy if name == robot]
        utilisation[robot] = _union_length(spans, 0.0, span) / span if span > 0 else 0.0
    return {
        'sent': len(records), 'accepted': len(accepted), 'rejected': len(records) - len(accepted),
        'delivered': len(delivered), 'failed': len(failed), 'canceled': len(canceled),
        'open': len(open_), 'pair_tasks': sum(r.needs_pair for r in accepted),
        'pair_delivered': sum(r.needs_pair for r in delivered),
        'span_s': span, 'shift_s': shift_s, 'delivered_per_minute': per_minute,
        'throughput_per_min': len(delivered) / (span / 60.0) if span > 0 else 0.0,
        'latency_s': latency,
        'latency_p50_s': percentile(latency, 50), 'latency_p90_s': percentile(latency, 90),
        'latency_max_s': max(latency) if latency else float('nan'),
        'utilisation': utilisation,
        # every accepted task ended delivered or failed with a reason
        'all_accounted': not open_ and not canceled and not no_reason,
        'unaccounted': [r.name for r in open_ + canceled + no_reason],
    }
