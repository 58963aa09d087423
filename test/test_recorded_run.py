"""A recorded ROS run: launcher with --record, a goal over DDS, a rosbag2 MCAP that rosbags reads,
and the report built from it (Table 5.1 row and the four figures, no collision)."""
from __future__ import annotations

import json
import math
import time

import pytest
from rosbags.rosbag2 import Reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from omnifleet_core.fleet.scenario import write_open_floor_scenario
from omnifleet_core.geometry import Pose2D
from omnifleet_ros.mission import MissionClient
from omnifleet_ros.report import collision_sections, records_from_run, write_report
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id


def _to_segment(p, a, b) -> float:
    """Distance [m] from point ``p`` to the segment ``a``-``b`` (2-tuples)."""
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    u = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / length2))
    return math.hypot(p[0] - a[0] - u * ax, p[1] - a[1] - u * ay)


@pytest.mark.timeout(240)
def test_record_a_goal_and_report_it(tmp_path, monkeypatch):
    domain = unique_domain_id()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    bag = tmp_path / 'bag'
    # On an open floor: the L-path's corner (0.75, 0.75) is a rack cell of the warehouse.
    scenario = write_open_floor_scenario(tmp_path / 'floor', {'robot1': Pose2D(0.25, 0.25, 0.0)})
    launcher = Process(omnifleet_command('launch', '--sim', '--scenario', str(scenario), '--noise',
                                         'realistic', '--record', str(bag)), ros_env(domain), 'launch')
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
        # (not asserted here: a failure above would be hidden behind the stop's exit code)
        stopped = launcher.stop(timeout_s=10)
    assert stopped == 0, launcher.output_tail(40)
    assert 'recorder: wrote' in launcher.output
    assert '[launch] stopping: 0 collision(s) in simulation' in launcher.output
    with Reader(bag) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
    assert topics['/robot1/odom'] > 100 and topics['/robot1/ground_truth'] > 100
    assert topics['/robot1/cmd_vel'] > 50
    # Judged on the bag's ground truth, read here on its own (not through report.py): at the end of
    # the goal the robot is at its last waypoint (position tolerance 10 mm on the fused estimate),
    # and on the way it never left the L-path (start, two legs) by more than 20 mm.
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == '/robot1/ground_truth']
        truth = [(t, reader.deserialize(raw, c.msgtype).pose.pose.position)
                 for c, t, raw in reader.messages(connections=conns)]
    before = [(t, p) for t, p in truth if t <= event.start_ns]
    during = [p for t, p in truth if event.start_ns <= t <= event.end_ns]
    assert before and len(during) > 20, (len(before), len(during))
    start = before[-1][1]
    corners = [(start.x, start.y), (0.75, 0.25), (0.75, 0.75)]
    end = during[-1]
    final_error = math.hypot(end.x - 0.75, end.y - 0.75)
    off_path = max(min(_to_segment((q.x, q.y), corners[i], corners[i + 1]) for i in range(2))
                   for q in during)
    print(f'\nground truth in the bag: final error {final_error * 1000:.1f} mm, '
          f'max off the L-path {off_path * 1000:.1f} mm')
    assert final_error < 0.015, (end.x, end.y)
    assert off_path < 0.02, off_path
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
    collisions_md, collisions = collision_sections(tmp_path, ['bag'], events)
    assert collisions == [] and '**0 collision(s)**' in '\n'.join(collisions_md)
    report = write_report(tmp_path, records, mission, extra_sections=collisions_md)
    text = report.read_text()
    assert '| L-path | tracker | robot1 | yes |' in text
    assert len(list((tmp_path / 'figures').glob('*.png'))) == 4
