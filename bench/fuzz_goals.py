"""Fuzz benchmark: the goal fuzz test (test/test_fuzz_goals.py) with more generated goals.

    . scripts/env.sh && python3 bench/fuzz_goals.py [--scale 5] [--no-write]

Runs the test file with ``OMNIFLEET_FUZZ_SCALE`` (the base example counts times ``--scale``; 1
sends at least 2000 goals, the suite runs 0.25) against one launched simulated fleet of 2 robots
and its dashboard, and writes the `fuzz_goals` section of bench/RESULTS.md: goals per action server
and outcome, HTTP answers of the dashboard, node deaths and unanswered goals (both must be 0: the
test fails otherwise), the wall time and the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_section  # noqa: E402


def load_average() -> float:
    return float(Path('/proc/loadavg').read_text().split()[0])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scale', type=float, default=5.0, help='example-count factor (default 5)')
    parser.add_argument('--no-write', action='store_true', help='print, do not write RESULTS.md')
    args = parser.parse_args(argv)
    if not args.scale > 0:
        parser.error('--scale: must be > 0')
    with tempfile.TemporaryDirectory() as tmp:
        counts_file = Path(tmp) / 'counts.json'
        env = dict(os.environ, OMNIFLEET_FUZZ_SCALE=str(args.scale),
                   OMNIFLEET_FUZZ_COUNTS=str(counts_file))
        load_before = load_average()
        t0 = time.monotonic()
        run = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                              str(ROOT / 'test' / 'test_fuzz_goals.py')], cwd=ROOT, env=env)
        wall = time.monotonic() - t0
        load_after = load_average()
        if run.returncode != 0 or not counts_file.exists():
            print(f'fuzz run failed (exit {run.returncode}); RESULTS.md not written', file=sys.stderr)
            return 1
        counts = json.loads(counts_file.read_text())
    rows = '\n'.join(f'| {k} | {v} |' for k, v in sorted(counts.items())
                     if k not in ('goals', 'seconds'))
    body = (
        f'## Goal fuzzing (`bench/fuzz_goals.py`)\n\n'
        f'`. scripts/env.sh && python3 bench/fuzz_goals.py --scale {args.scale:g}`: generated goals '
        f'(extreme floats, NaN, huge lists, odd strings, unknown robots; hypothesis, derandomized) '
        f'to every action server of a launched simulated fleet of 2 robots over DDS and to its '
        f'dashboard over HTTP; accepted goals canceled at once.\n\n'
        f'{counts["goals"]} goals in {counts["seconds"]:.0f} s of fuzzing ({wall:.0f} s with the '
        f'launch; load average {load_before:.1f} before, {load_after:.1f} after, 2 cores): '
        f'**0 unanswered goals, 0 rejections without a reason, 0 node deaths** (the test fails on '
        f'any).\n\n| server and outcome | goals |\n| --- | --- |\n{rows}\n')
    print(body)
    if not args.no_write:
        write_section('fuzz_goals', body)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
