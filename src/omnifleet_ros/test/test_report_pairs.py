"""The report's coupled pairs: ground truth of a pair from its members', and the report command on a
demo run directory (mission.json and the bags its events name)."""
from __future__ import annotations

import argparse
import json

import numpy as np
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



def test_odometry_in_a_bag_is_timed_by_its_stamps(tmp_path):
    """A recorder that falls behind writes poses seconds after the instant they describe, and
    unevenly across topics (2-8 s in a 20-robot shift): the report times odometry by its header
    stamp (the recording time where the stamp is zero), in stamp order."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from omnifleet_ros.report import read_bag
    store = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / 'bag'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/robot1/ground_truth', 'nav_msgs/msg/Odometry', typestore=store)
        for recorded_s, stamp_s, x in ((10, 6, 2.0), (11, 5, 1.0), (12, 0, 3.0)):
            msg = _odometry(store, stamp_s * 1_000_000_000, x)
            writer.write(conn, recorded_s * 1_000_000_000,
                         store.serialize_cdr(msg, 'nav_msgs/msg/Odometry'))
    samples = read_bag(bag)['/robot1/ground_truth']
    assert [(s[0], s[1]) for s in samples] == [(5_000_000_000, 1.0), (6_000_000_000, 2.0),
                                               (12_000_000_000, 3.0)]


def _odometry(store, stamp_ns: int, x: float):
    """A nav_msgs/Odometry of ``store`` at (x, 0) with identity orientation, stamped ``stamp_ns``."""
    t = store.types
    vector = t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    pose = t['geometry_msgs/msg/Pose'](position=t['geometry_msgs/msg/Point'](x=x, y=0.0, z=0.0),
                                       orientation=t['geometry_msgs/msg/Quaternion'](
                                           x=0.0, y=0.0, z=0.0, w=1.0))
    return t['nav_msgs/msg/Odometry'](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
            sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000), frame_id='map'),
        child_frame_id='base_link',
        pose=t['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=t['geometry_msgs/msg/TwistWithCovariance'](
            twist=t['geometry_msgs/msg/Twist'](linear=vector, angular=vector),
            covariance=np.zeros(36)))
