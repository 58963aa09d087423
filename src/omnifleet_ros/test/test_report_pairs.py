"""The report's coupled pairs: ground truth of a pair from its members', and the report command on a
demo run directory (mission.json and the bags its events name)."""
from __future__ import annotations

import argparse
import json

import pytest

from omnifleet_ros.cli import report as report_cli
from omnifleet_ros.report import _pair_members, _pair_truth

MISSION = {'events': [
    {'kind': 'dock', 'goal': {'robot_a': 'robot1', 'robot_b': 'robot2', 'mode': 0},
     'result': {'coupled_name': 'robot1_robot2'}, 'bag': 'bag_warehouse'},
    {'kind': 'navigate', 'robot': 'robot1_robot2', 'bag': 'bag_warehouse'}]}


def test_a_pairs_truth_is_the_midpoint_with_robot_as_heading():
    assert _pair_members('robot1_robot2', MISSION) == ('robot1', 'robot2')
    assert _pair_members('robot3_robot4', MISSION) is None
    streams = {'/robot1/ground_truth': [[10, 1.0, 2.0, -1.5], [30, 1.2, 2.0, -1.5]],
               '/robot2/ground_truth': [[11, 1.3, 2.0, -1.4], [31, 1.5, 2.0, -1.4]]}
    truth = _pair_truth(streams, 'robot1_robot2', MISSION)
    assert truth == [[10, pytest.approx(1.15), pytest.approx(2.0), -1.5],
                     [30, pytest.approx(1.35), pytest.approx(2.0), -1.5]]
    assert _pair_truth({}, 'robot1_robot2', MISSION) == []


def test_the_report_command_names_the_bags_a_run_directory_lacks(tmp_path, capsys):
    (tmp_path / 'mission.json').write_text(json.dumps(MISSION))
    args = argparse.Namespace(inputs=[str(tmp_path)], output='')
    assert report_cli.run(args) == 2
    assert 'bag_warehouse' in capsys.readouterr().err


@pytest.mark.parametrize('b_pose,verdict', [
    ((1.0, 2.30, 0.0), 'yes'),                 # beside robot1 on its +y side, at contact
    ((1.0015, 2.302, 0.005), 'yes'),           # within 2 mm, 5 mm, 0.5 deg
    ((1.5, 2.0, 0.0), 'no'),                   # where it started: "coupled" without moving
    ((1.003, 2.30, 0.0), 'no'),                # 3 mm across the approach axis
    ((1.0, 2.30, 0.012), 'no'),                # 0.7 deg
    ((1.0, 2.31, 0.0), 'no'),                  # 10 mm short of contact
    (None, '-')])
def test_a_dock_is_judged_on_ground_truth(b_pose, verdict):
    from omnifleet_ros.report import docked_on_truth
    event = {'kind': 'dock', 'goal': {'robot_a': 'robot1', 'robot_b': 'robot2', 'mode': 0},
             'outcome': 'succeeded', 'result': {'coupled_name': 'robot1_robot2'}, 'end_ns': 100}
    streams = {'/robot1/ground_truth': [[50, 1.0, 2.0, 0.0], [150, 5.0, 5.0, 0.0]]}
    if b_pose is not None:
        streams['/robot2/ground_truth'] = [[90, *b_pose], [200, 9.0, 9.0, 0.0]]
    assert docked_on_truth(streams, event) == verdict
