"""`omnifleet lifelong`: exit codes 0 / 2, the JSON document, checked by the independent validator
(no ROS involved)."""
import json

import pytest

from omnifleet_core.planning import parse_movingai_map
from omnifleet_core.planning.lifelong_check import check_lifelong
from omnifleet_ros.cli import main

# 'E' cells are free errand cells, as in the League of Robot Runners maps
MAP = 'type octile\nheight 5\nwidth 8\nmap\n.E..E..E\n.@@.@@@.\n........\n.@@.@@@.\nE..E..E.\n'
WIDTH = 8
AGENTS = [0, 3, 16, 23, 39]
TASKS = [1, 4, 7, 32, 35, 38, 18, 20, 1, 38, 4, 32, 7, 35, 20, 18] * 5


def cell(v):
    return (v % WIDTH, v // WIDTH)


def write_case(tmp_path, agents=AGENTS, tasks=TASKS, map_text=MAP):
    (tmp_path / 'w.map').write_text(map_text)
    (tmp_path / 'w.agents').write_text('\n'.join(str(v) for v in [len(agents), *agents]) + '\n')
    (tmp_path / 'w.tasks').write_text('\n'.join(str(v) for v in [len(tasks), *tasks]) + '\n')
    return tmp_path / 'w.map', tmp_path / 'w.agents', tmp_path / 'w.tasks'


def run(tmp_path, *extra, team='4', steps='60', files=None):
    m, a, t = files or write_case(tmp_path)
    out = tmp_path / 'run.json'
    code = main(['lifelong', '--map', str(m), '--agents', str(a), '--tasks', str(t), '--team', team,
                 '--steps', steps, '--json', str(out), *extra])
    return code, out


@pytest.mark.parametrize('rule,reveal', [('fixed', None), ('free', None), ('free', '2')])
def test_run_writes_a_valid_document(tmp_path, capsys, rule, reveal):
    extra = ['--assignment', rule] + (['--reveal', reveal] if reveal else [])
    code, out = run(tmp_path, *extra, '--step-time-limit', '1.0')
    assert code == 0
    doc = json.loads(out.read_text())
    for key in ('tasks_completed', 'steps', 'throughput', 'planning_time_s', 'timeouts', 'paths', 'assignments'):
        assert key in doc
    assert set(doc['planning_time_s']) == {'p50', 'p99', 'max'}
    assert doc['steps'] == 60 and len(doc['paths']) == 4 and all(len(p) == 61 for p in doc['paths'])
    assert doc['reveal'] == (int(reveal) if reveal else 6)  # default: 1.5 x 4
    assert doc['tasks_completed'] > 10
    check_lifelong(parse_movingai_map(MAP).blocked, [cell(v) for v in AGENTS[:4]], [cell(v) for v in TASKS],
                   doc, rule, doc['reveal'])
    assert 'throughput' in capsys.readouterr().out


def test_missed_step_limit_is_counted(tmp_path):
    code, out = run(tmp_path, '--step-time-limit', '1e-9', steps='10')
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc['timeouts'] == 10 and doc['tasks_completed'] == 0
    assert all(p == [p[0]] * 11 for p in doc['paths'])
    check_lifelong(parse_movingai_map(MAP).blocked, [cell(v) for v in AGENTS[:4]], [cell(v) for v in TASKS],
                   doc, 'fixed', doc['reveal'])


@pytest.mark.parametrize('agents,tasks,extra,team,needle', [
    (AGENTS, TASKS, [], '6', 'team: 6 agents asked for'),
    (AGENTS, TASKS, [], '0', '--team: must be >= 1'),
    ([0, 3, 9], TASKS, [], '3', 'agent 2: cell 9 (col 1, row 1) is blocked'),
    ([0, 3, 40], TASKS, [], '3', 'agent 2: cell 40 is off the 8 x 5 map'),
    ([0, 0], TASKS, [], '2', 'start on the same cell'),
    (AGENTS, [1, 9], [], '2', 'task 1: cell 9 (col 1, row 1) is blocked'),
    (AGENTS, [1, -1], [], '2', 'task 1: cell -1 is off'),
    (AGENTS, TASKS, ['--steps', '0'], '2', '--steps: must be >= 1'),
    (AGENTS, TASKS, ['--reveal', '0', '--assignment', 'free'], '2', '--reveal: must be >= 1'),
    (AGENTS, TASKS, ['--step-time-limit', '0'], '2', '--step-time-limit: must be > 0'),
])
def test_bad_input_exit_2(tmp_path, capsys, agents, tasks, extra, team, needle):
    files = write_case(tmp_path, agents, tasks)
    code, out = run(tmp_path, *extra, team=team, files=files)
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err and err.startswith('omnifleet lifelong: error:')
    assert not out.exists()


def test_bad_files_exit_2(tmp_path, capsys):
    m, a, t = write_case(tmp_path)
    a.write_text('3\n0\n3\n')
    assert run(tmp_path, files=(m, a, t), team='2')[0] == 2
    assert 'the first line says 3 agents, the file has 2' in capsys.readouterr().err
    t.write_text('2\n1\nseven\n')
    a.write_text('2\n0\n3\n')
    assert run(tmp_path, files=(m, a, t), team='2')[0] == 2
    assert "line 3: expected one integer, got 'seven'" in capsys.readouterr().err
    assert run(tmp_path, files=(tmp_path / 'none.map', a, t), team='2')[0] == 2
    assert 'cannot read map' in capsys.readouterr().err
    assert run(tmp_path, files=(m, tmp_path / 'none.agents', t), team='2')[0] == 2
    assert 'cannot read agent file' in capsys.readouterr().err
    walled = MAP.replace('.@@.@@@.\n........\n.@@.@@@.', '.@@.@@@.\n@@@@@@@@\n.@@.@@@.')
    files = write_case(tmp_path, [0, 3], [1, 38], map_text=walled)
    assert run(tmp_path, files=files, team='2')[0] == 2
    assert 'task 1 at (6, 4) is unreachable' in capsys.readouterr().err
