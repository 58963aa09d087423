"""State files of restartable nodes: written whole (a kill mid-write leaves the previous state),
read back for exactly the robots of the process, bad content refused naming the file and field."""
from __future__ import annotations

import json

import pytest

from omnifleet_core.state_file import read_state, write_state

FIELDS = {'truth': 3, 'wheel_angles': 3}


def test_round_trip_and_no_file_yet(tmp_path):
    path = tmp_path / 'bridge.json'
    assert read_state(path, ['robot1'], FIELDS) is None
    state = {'robots': {'robot1': {'truth': [1.0, 2.0, 0.5], 'wheel_angles': [0.0, 1.0, 2.0]}}}
    write_state(path, state)
    assert read_state(path, ['robot1'], FIELDS) == state['robots']
    assert [p.name for p in tmp_path.iterdir()] == ['bridge.json']     # no temporary file left


@pytest.mark.parametrize('content, problem', [
    ('{"robots": {"robot1": {"truth": [1', 'not JSON'),
    ('{"robots": {"robot2": {}}}', "holds robots ['robot2'], this process hosts ['robot1']"),
    ('{"robots": {"robot1": {"truth": [1, 2], "wheel_angles": [0, 0, 0]}}}',
     'robots.robot1.truth: need 3 finite numbers'),
    ('{"robots": {"robot1": {"truth": [1, 2, NaN], "wheel_angles": [0, 0, 0]}}}',
     'robots.robot1.truth: need 3 finite numbers'),
])
def test_bad_state_files_are_refused_by_name(tmp_path, content, problem):
    path = tmp_path / 'bridge.json'
    path.write_text(content)
    with pytest.raises(ValueError, match='state file .*bridge.json') as err:
        read_state(path, ['robot1'], FIELDS)
    assert problem in str(err.value)


def test_a_write_replaces_the_file_in_one_step(tmp_path, monkeypatch):
    path = tmp_path / 'bridge.json'
    write_state(path, {'robots': {'robot1': {'truth': [0, 0, 0], 'wheel_angles': [0, 0, 0]}}})

    def crash(*_args, **_kwargs):
        raise OSError('killed mid-write')
    monkeypatch.setattr('omnifleet_core.state_file.os.replace', crash)
    with pytest.raises(OSError):
        write_state(path, {'robots': {'robot1': {'truth': [9, 9, 9], 'wheel_angles': [0, 0, 0]}}})
    assert json.loads(path.read_text())['robots']['robot1']['truth'] == [0, 0, 0]
