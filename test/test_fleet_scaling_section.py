"""bench/fleet_scaling.py writes its own section of bench/RESULTS.md from what one invocation measured
(command, time, load before the run, table, summary), leaving the other sections as they are."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
BENCH = Path(__file__).resolve().parents[1] / 'bench'
sys.path.insert(0, str(BENCH))

import fleet_scaling  # noqa: E402
from _results import write_section  # noqa: E402


def _row(executor, n, localization, real_time, rate=19.9):
    return {'executor': executor, 'robots': n, 'localization': localization, 'bridge_hz': 50.0,
            'processes': 4, 'load_start': 1.2, 'load_end': 1.4, 'rate_hz': rate, 'rate_min_hz': rate - 0.1,
            'p50_ms': 50.0, 'p99_ms': 61.5, 'max_ms': 70.25, 'idle_p99_ms': 51.0, 'idle_max_ms': 52.0,
            'cpu_pct': 80.0, 'cpu_by_kind': {'mock_bridge': 30.0, 'navigate_server': 50.0},
            'latency_s': [0.049, 0.047, 0.050], 'fleet_goal_failures': [], 'real_time': real_time,
            'reference_ms': 48.4}


def test_section_is_written_from_the_run_and_other_sections_are_kept(tmp_path):
    results = tmp_path / 'RESULTS.md'
    other = '<!-- BEGIN tracking -->\n## tracking\n\nkeep me\n<!-- END tracking -->'
    results.write_text(f'# Benchmark results\n\n{other}\n\n<!-- BEGIN fleet_scaling -->\nold, by hand\n'
                       '<!-- END fleet_scaling -->\n')
    runs4 = [('events', 6, 'odom', 50.0, 0.0), ('events', 12, 'odom', 50.0, 0.0),
             ('events', 6, 'fused', 50.0, 0.0)]
    rows = [_row('events', 6, 'odom', True), _row('events', 12, 'odom', False, rate=17.5),
            {'executor': 'events', 'robots': 6, 'localization': 'fused', 'bridge_hz': 50.0,
             'error': 'FleetMove goal rejected', 'reference_ms': 61.6}]
    args = argparse.Namespace(runs='events:6:odom,events:12:odom,events:6:fused', robots='10,25,50',
                              executors='default,events', window=5.0, localization='fused')
    command = fleet_scaling.command_line(args)
    assert command == ('python3 bench/fleet_scaling.py --runs events:6:odom,events:12:odom,'
                       'events:6:fused --window 5')
    body = fleet_scaling.section(rows, runs4, command, '2026-12-17 08:30 UTC', '08:32 UTC', 3.75, 2)
    write_section('fleet_scaling', body, results)
    text = results.read_text()
    assert other in text and 'old, by hand' not in text
    section = text.split('<!-- BEGIN fleet_scaling -->')[1].split('<!-- END fleet_scaling -->')[0]
    assert f'Command: `{command}`' in section
    assert '2026-12-17 08:30 UTC to 08:32 UTC' in section and 'load average 3.8 before' in section
    assert 'The machine was busy: a load average above its 2 cores' in section    # 3.75 > 2
    assert 'was busy' not in fleet_scaling.section(rows, runs4, command, '', '', 1.9, 2)
    lines = [line for line in section.splitlines() if line.startswith('| events |')]
    assert len(lines) == 3, section
    assert lines[0].startswith('| events | odom | 50 | 6 | 4 | 1.2 / 1.4 | 19.90 / 19.80 | 50.0 / 61.5 / 70.2 |')
    assert lines[0].endswith('| 48 | 49 / 47 / 50 | yes |') and lines[1].endswith('| no |')
    assert 'failed: FleetMove goal rejected' in lines[2] and lines[2].endswith('| 62 | | no |')
    header = section.split('\n| events |')[0].splitlines()[-2:]
    assert all(line.count('|') == lines[0].count('|') for line in header + lines), section
    assert 'Reference loop: the CPU time of 1,000,000 iterations' in section
    # The summary: the largest real-time fleet per configuration, from these rows only.
    assert ('Largest fleet in real time: events executor, odom localization, bridges at 50 Hz: 6 of '
            '[6, 12]; events executor, fused localization, bridges at 50 Hz: none of [6].') in section
    # Written twice, the section is replaced, not appended.
    write_section('fleet_scaling', body, results)
    assert results.read_text() == text
    # A row with the odometry below the simulator's step (`--runs events:6:odom:50/25`).
    slow_odom = dict(rows[0], odom_hz=25.0)
    assert '| events | odom | 50 / 25 | 6 |' in fleet_scaling.table([slow_odom])
    assert 'bridges at 50 / 25 Hz: 6 of [6]' in fleet_scaling.summary(
        [slow_odom], [('events', 6, 'odom', 50.0, 25.0)])


def test_a_row_whose_load_goals_ended_early_says_so_and_is_not_real_time():
    row = _row('events', 50, 'odom', False)
    log = [  # as the launcher prints its navigate servers' lines
        '[navigate_server[robot1-robot25]] [WARN] [1797507631.796267247] [navigate_server_0]: robot5: '
        'goal ended: no pose for 0.84 s (limit 0.5 s): robot stopped (max deviation 0.0 mm, 1.7 s)',
        '[navigate_server[robot1-robot25]] [INFO] [1797507630.087562660] [navigate_server_0]: robot4: '
        'following 2 waypoints (4.00 m) with tracker',
        '[navigate_server[robot1-robot25]] [INFO] [1797507631.811913456] [navigate_server_0]: robot6: '
        'goal ended: arrived (max deviation 0.4 mm, 1.7 s)']
    row['load_goals_ended'] = fleet_scaling.ended_goals(log)
    assert row['load_goals_ended'] == ['robot5: no pose for 0.84 s (limit 0.5 s): robot stopped',
                                       'robot6: arrived']
    line = fleet_scaling.table([row]).splitlines()[-1]
    assert line.endswith('| no (2 load goal(s) ended early, first robot5: no pose for 0.84 s (limit '
                         '0.5 s): robot stopped) |'), line
