"""The tracker under a long control-loop round trip: told of it (as navigate_server measures it) or not.

A serial robot's staging move on a loaded machine (the CI failure of stop 26): along the aisle of
row 4 of the warehouse map (0.5 m wide, racks either side: 0.1 m of room each side of the 0.30 m
footprint), 0.55 m at 0.15 m/s, facing across the aisle, with a dead time in the loop, half on the
pose's way in and half on the command's way out (omnifleet_core.tracking.run_tracking(loop_delay_s)),
the control period drawn from 50 +- 20 ms. Per round trip: the worst distance across the aisle from
its centre line on ground truth, over the seeds, and the median time to arrive.

    python3 bench/loop_delay.py            # 5 seeds, a few seconds; writes section loop_delay
    python3 bench/loop_delay.py --quick    # 2 seeds, no RESULTS.md update
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

from _results import write_section  # noqa: E402

from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.tracking import run_tracking  # noqa: E402

AISLE = [Pose2D(3.75, 2.25, -math.pi / 2), Pose2D(3.20, 2.25, -math.pi / 2)]
ROOM_M = 0.10          # from the centre line to the racks, for the 0.15 m footprint radius
DELAYS_S = (0.0, 0.2, 0.3, 0.4, 0.6, 1.0, 2.0)


def measure(delay_s: float, told: bool, seed: int) -> tuple[float, bool, float]:
    run = run_tracking(AISLE, 'tracker', 'realistic', seed, max_speed_mps=0.15, loop_delay_s=delay_s,
                       tell_delay=told, period_jitter_s=0.02, timeout_s=120.0)
    across = max(abs(s.truth.y - AISLE[0].y) for s in run.samples)
    return across, run.reached, run.duration_s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='2 seeds, no RESULTS.md update')
    args = ap.parse_args(argv)
    seeds = range(2 if args.quick else 5)
    rows = ['| round trip [s] | told: worst across [mm] | told: arrived | told: median time [s] '
            '| not told: worst across [mm] | not told: arrived | into the racks (not told) |',
            '|---|---|---|---|---|---|---|']
    for delay in DELAYS_S:
        cells = []
        hits = 0
        for told in (True, False):
            runs = [measure(delay, told, s) for s in seeds]
            worst = max(r[0] for r in runs)
            arrived = sum(r[1] for r in runs)
            cells += [f'{worst * 1000:.1f}', f'{arrived}/{len(runs)}']
            if told:
                cells.append(f'{statistics.median(r[2] for r in runs):.1f}')
            else:
                hits = sum(r[0] > ROOM_M for r in runs)
        rows.append(f'| {delay:.1f} | ' + ' | '.join(cells) + f' | {hits}/{len(seeds)} |')
        print(rows[-1], flush=True)
    md = ('## loop_delay: the tracker under a long control-loop round trip\n\n'
          'Command: `python3 bench/loop_delay.py` (pure simulation, no ROS; '
          f'{len(seeds)} seeds per row). A serial robot\'s staging move along a 0.5 m aisle '
          '(0.55 m at 0.15 m/s, facing across it, realistic noise, control period 50 +- 20 ms) with '
          'a dead time in the loop, half each way. "Told": the tracker is given the round trip, as '
          'navigate_server measures it (twice the age of the odometry reading it steers by); beyond '
          '0.25 s it scales its feedback and speed by 0.25 s / round trip and pauses drive '
          'identification. "Into the racks": more than 0.10 m from the centre line, where the '
          '0.15 m footprint meets the racks.\n\n' + '\n'.join(rows) + '\n')
    if not args.quick:
        write_section('loop_delay', md)
    return 0


if __name__ == '__main__':
    sys.exit(main())
