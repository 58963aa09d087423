"""`omnifleet plan`: exit codes 0 / 1 / 2, the JSON document, the figure (no ROS involved)."""
import json

import pytest

from omnifleet_core.planning import parse_movingai_map, plan_violations
from omnifleet_ros.cli import main

WALLED_IN = 'type octile\nheight 3\nwidth 6\nmap\n@@@...\n......\n@@@...\n'


def write_case(tmp_path, rows):
    (tmp_path / 'm.map').write_text(WALLED_IN)
    lines = ['version 1'] + [f'0\tm.map\t6\t3\t{sx}\t{sy}\t{gx}\t{gy}\t0' for sx, sy, gx, gy in rows]
    (tmp_path / 'm.scen').write_text('\n'.join(lines) + '\n')
    return tmp_path / 'm.map', tmp_path / 'm.scen'


def run_plan(map_path, scen_path, out, *extra):
    return main(['plan', '--map', str(map_path), '--scen', str(scen_path), '--json', str(out), *extra])


def test_solved_writes_valid_plan_and_figure(tmp_path):
    m, s = write_case(tmp_path, [(2, 1, 1, 1), (0, 1, 5, 0), (5, 2, 3, 0)])
    out, png = tmp_path / 'plan.json', tmp_path / 'plan.png'
    assert run_plan(m, s, out, '--agents', '3', '--algorithm', 'sipp', '--figure', str(png)) == 0
    doc = json.loads(out.read_text())
    assert doc['solved'] is True and doc['algorithm'] == 'sipp'
    for key in ('runtime_s', 'sum_of_costs', 'makespan', 'paths'):
        assert key in doc
    starts, goals = [(2, 1), (0, 1), (5, 2)], [(1, 1), (5, 0), (3, 0)]
    assert plan_violations(parse_movingai_map(WALLED_IN), starts, goals, doc['paths']) == []
    assert doc['sum_of_costs'] == sum(len(p) - 1 for p in doc['paths'])
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_unsolved_exit_1_and_json_written(tmp_path):
    m, s = write_case(tmp_path, [(2, 1, 1, 1), (0, 1, 5, 0)])
    out = tmp_path / 'plan.json'
    assert run_plan(m, s, out, '--agents', '2', '--algorithm', 'paper') == 1
    doc = json.loads(out.read_text())
    assert doc['solved'] is False and doc['paths'] == []


@pytest.mark.parametrize('rows,agents,needle', [
    ([(0, 0, 5, 0)], '1', 'robot 0: start on an obstacle'),
    ([(3, 0, 9, 9)], '1', 'robot 0: goal outside the map'),
    ([(3, 0, 5, 0), (4, 0, 5, 0)], '2', 'robot 1: goal shared'),
    ([(3, 0, 5, 0)], '5', 'asked for 5 agents'),
])
def test_bad_input_exit_2(tmp_path, capsys, rows, agents, needle):
    m, s = write_case(tmp_path, rows)
    out = tmp_path / 'plan.json'
    assert run_plan(m, s, out, '--agents', agents) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_missing_map_exit_2(tmp_path, capsys):
    _m, s = write_case(tmp_path, [(3, 0, 5, 0)])
    assert run_plan(tmp_path / 'nope.map', s, tmp_path / 'o.json', '--agents', '1') == 2
    assert 'cannot read map' in capsys.readouterr().err
