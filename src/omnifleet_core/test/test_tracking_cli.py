"""`omnifleet track` end to end, in process (the CLI module lives in omnifleet_ros but is ROS-free)."""
import json

import pytest

from test_tracking import JSON_FIELDS

cli = pytest.importorskip('omnifleet_ros.cli')


def test_track_cli_writes_json_and_plots(tmp_path, capsys):
    wp = tmp_path / 'leg.yaml'
    wp.write_text('waypoints:\n  - {x: 0, y: 0, theta: 0}\n  - {x: 0.5, y: 0.3, theta: 0.4}\n')
    out = tmp_path / 'run.json'
    code = cli.main(['track', '--waypoints', str(wp), '--controller', 'seed', '--noise', 'realistic',
                     '--seed', '4', '--json', str(out), '--plots', str(tmp_path / 'plots')])
    assert code == 0
    rec = json.loads(out.read_text())
    assert set(rec) == JSON_FIELDS and rec['path'] == 'leg' and rec['controller'] == 'seed'
    pngs = sorted(p.name for p in (tmp_path / 'plots').glob('*.png'))
    assert len(pngs) == 4 and all(p.startswith('leg_seed_realistic_s4_') for p in pngs)
    assert 'reached the goal' in capsys.readouterr().out


def test_track_cli_rejects_bad_file(tmp_path, capsys):
    wp = tmp_path / 'bad.yaml'
    wp.write_text('waypoints: [{x: 0, y: 0}]\n')
    assert cli.main(['track', '--waypoints', str(wp)]) == 2
    assert 'at least 2' in capsys.readouterr().err
