"""omnifleet report: turn recorded runs into report.md with the report's figures and Table 5.1.

    scripts/omnifleet report RUN_DIR            # a run of scripts/demo (mission.json + its bags)
    scripts/omnifleet report A.json B.json -o OUT_DIR   # records of `omnifleet track --json`
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

COMMAND = 'report'
HELP = 'write report.md (figures, Table 5.1 side by side with the paper) from recorded runs'


def add_arguments(parser) -> None:
    parser.add_argument('inputs', nargs='+', help='a run directory, or track JSON files')
    parser.add_argument('-o', '--output', default='',
                        help='output directory (default: the run directory)')


def run(args) -> int:
    from omnifleet_ros.report import (collision_sections, records_from_run, warehouse_sections,
                                      write_report)
    records, mission, out = [], None, args.output
    for item in args.inputs:
        path = Path(item)
        if path.is_dir():
            mission = (json.loads((path / 'mission.json').read_text())
                       if (path / 'mission.json').exists() else None)
            bags = {e.get('bag', 'bag') for e in (mission or {}).get('events', [])} or {'bag'}
            if mission is None or not all((path / b).is_dir() for b in bags):
                print(f'{path}: not a run directory (needs mission.json and the bags it names: '
                      f'{", ".join(sorted(bags))})', file=sys.stderr)
                return 2
            records += records_from_run(path)
            out = out or str(path)
        elif path.suffix == '.json' and path.exists():
            records.append(json.loads(path.read_text()))
        else:
            print(f'{path}: neither a run directory nor a track JSON file', file=sys.stderr)
            return 2
    if not out:
        print('-o/--output: needed when the inputs are JSON files', file=sys.stderr)
        return 2
    extra = warehouse_sections(out, mission) if mission else []
    collisions = []
    if mission:
        bags = sorted({e.get('bag', 'bag') for e in mission.get('events', [])})
        parts, collisions = collision_sections(out, bags, mission.get('events', []))
        extra += parts
    report = write_report(out, records, mission, extra_sections=extra)
    if mission:
        print(f'collisions in simulation: {len(collisions)}')
    print(f'report: {report}')
    return 0
