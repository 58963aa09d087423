"""A recorded ROS run: launcher with --record, a goal over DDS, a rosbag2 MCAP that rosbags reads,
and the report built from it (Table 5.1 row and the four figures)."""
from __future__ import annotations

import json
import time

import pytest
from rosbags.rosbag2 import Reader

from omnifleet_core.geometry import Pose2D
from omnifleet_ros.mission import MissionClient
from omnifleet_ros.report import records_from_run, write_report
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id


@pytest.mark.timeout(240)
def test_record_a_goal_and_report_it(tmp_path, monkeypatch):
    domain = unique_domain_id()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    bag = tmp_path / 'bag'
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', '1', '--noise', 'realistic',
                                         '--record', str(bag)), ros_env(domain), 'launch')
    events = []
    try:
        launcher.wait_for_line(r'\[launch\] ready', 120)
        client = MissionClient(log=lambda *_: None)
        try:
            event = client.navigate('robot1', [Pose2D(0.75, 0.25, 0.0), Pose2D(0.75, 0.75, 0.0)],
                                    controller='tracker', timeout_s=60)
        finally:
            client.close()
        assert event.outcome == 'succeeded', event.result
        events.append(dict(vars(event), label='L-path'))
        time.sleep(0.5)
    finally:
        assert launcher.stop(timeout_s=10) == 0
    assert 'recorder: wrote' in launcher.output
    with Reader(bag) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
    assert topics['/robot1/odom'] > 100 and topics['/robot1/ground_truth'] > 100
    assert topics['/robot1/cmd_vel'] > 50
    mission = {'started': 'test', 'noise': 'realistic', 'seed': 0, 'events': events}
    (tmp_path / 'mission.json').write_text(json.dumps(mission))
    records = records_from_run(tmp_path)
    assert len(records) == 1, (records, events)
    r = records[0]
    assert r['reached'] and r['path'] == 'L-path' and r['controller'] == 'tracker'
    # The figures the server reported and the ones measured from the bag agree (odometry frame).
    # The bag holds every odometry sample, the server measures at its 20 Hz ticks, which a busy
    # machine stalls: the bag's figure is never much below the server's, and close to it.
    server_max = event.result['max_deviation_m']
    assert server_max - 0.002 <= r['odom_max_deviation_m'] <= server_max + 0.008, (r, server_max)
    # Tracking quality is the benchmark's business (sub-mm on a quiet machine); stalled ticks on a
    # loaded CI machine were measured to give up to 34 mm here, so this only catches gross failures.
    assert r['odom_max_deviation_m'] < 0.06
    report = write_report(tmp_path, records, mission)
    text = report.read_text()
    assert '| L-path | tracker | robot1 | yes |' in text
    assert len(list((tmp_path / 'figures').glob('*.png'))) == 4
