"""``scripts/demo --shift``: a short shift over real DDS (the launcher's processes, the task dispatcher,
the recorder), and the report's claims checked against the bag's ground truth, independently of the
report's own code (omnifleet_ros.report) where it matters:

- the demo exits 0, and every accepted task is in the report, delivered or failed with a reason;
- every task the report calls delivered was done on ground truth: a single task's robot stood on the
  pick-up cell and later on the drop-off cell (within AT_M of the centre), after the task was sent; a
  pair task's two robots stood docked (centres at most 0.32 m apart) with their centre on the
  drop-off;
- the throughput per minute adds up to the delivered tasks, and the latency figures are those of the
  records;
- the closest approach the report claims is the one computed here from the bag's ground truth (the two
  robots of a pair task excepted while they served it), and it is above touching (0.30 m);
- the bag's /sim/collisions is empty, and the report says 0 collisions.

Four robots, not 8, and a short shift: 0.25 min of arrivals at 16 tasks/min, errands of at most 8 cells
(seed 1: two single tasks and a pair task, all four robots busy at once; the pair's aisle holds the
drop-off of a single task, so the robot parked there is moved aside before the carry). Eight robots on
the 2 shared cores take about a minute to come up and their tasks a minute or two, well past the
90 s a test may take.
"""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from omnifleet_ros.report import read_bag
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id

# A scenario (scripts/test runs it with OMNIFLEET_TEST_SCENARIOS=1): 2-3.5 min, and a shift still
# meets a collision now and then (docs/tasks.md, "Known problems").
pytestmark = [pytest.mark.timeout(300), pytest.mark.scenario]
AT_M = 0.05
DOCKED_M = 0.32
ROBOTS = 4


def truth(streams, robot):
    return np.array(streams[f'/{robot}/ground_truth'], dtype=float)


def visited(track, points, since_ns, tol=AT_M) -> bool:
    i = 0
    for t, x, y, _ in track:
        if t >= since_ns and math.hypot(x - points[i][0], y - points[i][1]) < tol:
            i += 1
            if i == len(points):
                return True
    return False


def pair_at(streams, robots, point, since_ns) -> bool:
    a, b = truth(streams, robots[0]), truth(streams, robots[1])
    bx = np.interp(a[:, 0], b[:, 0], b[:, 1])
    by = np.interp(a[:, 0], b[:, 0], b[:, 2])
    ok = ((a[:, 0] >= since_ns) & (np.hypot(a[:, 1] - bx, a[:, 2] - by) <= DOCKED_M)
          & (np.hypot((a[:, 1] + bx) / 2 - point[0], (a[:, 2] + by) / 2 - point[1]) < AT_M))
    return bool(ok.any())


def closest(streams, robots, excepted) -> float:
    tracks = {r: truth(streams, r) for r in robots}
    t0 = max(t[0, 0] for t in tracks.values())
    t1 = min(t[-1, 0] for t in tracks.values())
    times = np.arange(t0, t1, 1e8)
    best = math.inf
    for i, a in enumerate(robots):
        for b in robots[i + 1:]:
            ta, tb = tracks[a], tracks[b]
            d = np.hypot(np.interp(times, ta[:, 0], ta[:, 1]) - np.interp(times, tb[:, 0], tb[:, 1]),
                         np.interp(times, ta[:, 0], ta[:, 2]) - np.interp(times, tb[:, 0], tb[:, 2]))
            keep = np.ones_like(d, dtype=bool)
            for members, s, e in excepted:
                if {a, b} <= members:
                    keep &= ~((times >= s - 5e9) & (times <= e + 5e9))
            if keep.any():
                best = min(best, float(d[keep].min()))
    return best


def test_a_short_shift_and_its_report_agree_with_the_ground_truth(tmp_path):
    domain = unique_domain_id()
    with Process(omnifleet_command('demo', '--shift', '0.25', '--robots', str(ROBOTS), '--task-rate',
                                   '16', '--pair-share', '0.3', '--max-task-cells', '8', '--seed', '1',
                                   '--noise', 'ideal', '--localization', 'odom', '--drain', '200',
                                   '--runs-dir', str(tmp_path), '--domain-id', str(domain)),
                 ros_env(domain), 'demo') as demo:
        code = demo.wait(280)
        out = demo.output
    assert code == 0, out[-6000:]
    run_dir = next(p for p in tmp_path.iterdir() if (p / 'mission.json').exists())
    check_shift_run(run_dir)


def check_shift_run(run_dir):
    """The report's and mission.json's claims against the bag's ground truth."""
    shift = json.loads((run_dir / 'mission.json').read_text())['shift']
    report = (run_dir / 'report.md').read_text()
    records, f = shift['records'], shift['figures']
    accepted = [r for r in records if r['accepted']]
    assert len(accepted) == 3 and any(r['needs_pair'] for r in accepted), records
    # Every accepted task is in the report with its outcome: delivered, or failed with a reason.
    for r in accepted:
        assert r['state'] == 'delivered' or (r['state'] == 'failed' and r['error_msg']), r
        assert re.search(rf"^\| {r['name']} \|[^\n]*\| {r['state']} \|", report, re.M), r['name']
    streams = read_bag(run_dir / 'bag_shift')
    robots = shift['robots']
    # Delivered on ground truth.
    for r in accepted:
        if r['state'] != 'delivered':
            continue
        since = shift['start_ns'] + int(r['sent_s'] * 1e9)
        if r['needs_pair']:
            assert pair_at(streams, r['robots'], r['dropoff'], since), r
        else:
            assert visited(truth(streams, r['robots'][0]), [r['pickup'], r['dropoff']], since), r
    delivered = [r for r in accepted if r['state'] == 'delivered']
    assert sum(f['delivered_per_minute']) == f['delivered'] == len(delivered)
    latencies = sorted(r['ended_s'] - r['accepted_s'] for r in delivered)
    assert f['latency_max_s'] == pytest.approx(latencies[-1])
    assert f['latency_p50_s'] == pytest.approx(float(np.median(latencies)))
    for robot, share in f['utilisation'].items():
        assert 0.0 <= share <= 1.0, (robot, share)
    assert any(share > 0 for share in f['utilisation'].values())
    # The closest approach, from the bag, without the report's code.
    excepted = []
    for r in accepted:
        if r['needs_pair'] and r['busy']:
            excepted.append(({b[0] for b in r['busy']},
                             shift['start_ns'] + min(b[1] for b in r['busy']) * 1e9,
                             shift['start_ns'] + max(b[2] for b in r['busy']) * 1e9))
    gap = closest(streams, robots, excepted)
    assert shift['closest_approach_m'] == pytest.approx(gap, abs=0.002), (shift['closest_approach_m'], gap)
    assert gap > 0.30, gap
    assert f"**{gap * 1000:.0f} mm**" in report
    # No collision: the bag's own record, and the report's.
    assert not streams.get('/sim/collisions'), streams.get('/sim/collisions')
    assert '**0 collision(s)**' in report
    for figure in ('shift_throughput.png', 'shift_latency.png'):
        assert (run_dir / 'figures' / figure).stat().st_size > 1000
    print(f"{len(accepted)} tasks ({sum(r['needs_pair'] for r in accepted)} pair), "
          f"{f['delivered']} delivered in {f['span_s']:.0f} s; closest approach {gap * 1000:.0f} mm")
