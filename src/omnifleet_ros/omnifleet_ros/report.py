"""Reports from recorded runs: the report's figures and Table 5.1 side by side with the paper.

Inputs: a run directory written by ``scripts/demo`` (``mission.json`` with the goals sent and their
outcomes, ``bag/`` a rosbag2 MCAP recording of every robot's odom, ground_truth and wheel_states),
and/or JSON records of ``omnifleet track --json``. Each navigate goal becomes one tracking record (the
same dictionary ``track --json`` writes: truth, odom, wheel_speeds, waypoints), cut out of the bag by
the goal's start and end time, so recorded and offline runs are measured and drawn by the same code.
No rclpy: bags are read with ``rosbags``.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from omnifleet_core.control.base import signed_cross_track
from omnifleet_core.geometry import Pose2D
from omnifleet_core.tracking_plots import plot_run, target_indices

# The seed report's Table 5.1: maximum deviation and RMSE [cm] measured against odometry.
PAPER_TABLE_5_1 = {'straight': (31.2, 0.237), 'square': (3.52, 0.017), 'hexagram': (3.6, 0.009),
                   'circle': (2.66, 0.017)}


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def read_bag(bag_dir: str | Path) -> dict:
    """Per topic, the samples: odometry as [t_ns, x, y, theta], joint states as [t_ns, v1, v2, v3]."""
    streams: dict[str, list] = {}
    with AnyReader([Path(bag_dir)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        wanted = [c for c in reader.connections
                  if c.msgtype in ('nav_msgs/msg/Odometry', 'sensor_msgs/msg/JointState')]
        for connection, t_ns, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == 'nav_msgs/msg/Odometry':
                p = msg.pose.pose
                sample = [t_ns, p.position.x, p.position.y, _yaw(p.orientation)]
            else:
                sample = [t_ns, *[float(v) for v in msg.velocity[:3]]]
            streams.setdefault(connection.topic, []).append(sample)
    return streams


def _window(samples: list, start_ns: int, end_ns: int) -> list:
    return [s for s in samples if start_ns <= s[0] <= end_ns]


def cross_track_figures(samples: list, waypoints: list[Pose2D]) -> tuple[float, float]:
    """(max |cross-track| [m], RMSE [m]) of [t, x, y, theta] samples against the waypoint polyline."""
    if len(samples) == 0 or len(waypoints) < 2:
        return 0.0, 0.0
    poses = [Pose2D(x, y, th) for _t, x, y, th in samples]
    errors = [signed_cross_track(p, waypoints[i - 1], waypoints[i])
              for p, i in zip(poses, target_indices(poses, waypoints))]
    return max(abs(e) for e in errors), math.sqrt(sum(e * e for e in errors) / len(errors))


def records_from_run(run_dir: str | Path) -> list[dict]:
    """One tracking record per navigate goal of the run."""
    run_dir = Path(run_dir)
    mission = json.loads((run_dir / 'mission.json').read_text())
    streams = read_bag(run_dir / 'bag')
    records = []
    for event in mission['events']:
        if event['kind'] != 'navigate' or not event.get('end_ns'):
            continue
        robot = event['robot']
        odom = _window(streams.get(f'/{robot}/odom', []), event['start_ns'], event['end_ns'])
        truth = _window(streams.get(f'/{robot}/ground_truth', []), event['start_ns'], event['end_ns'])
        wheels = _window(streams.get(f'/{robot}/wheel_states', []), event['start_ns'], event['end_ns'])
        if not odom:
            continue
        t0 = odom[0][0]
        rel = lambda rows: [[(r[0] - t0) * 1e-9, *r[1:]] for r in rows]  # noqa: E731
        start = Pose2D(*odom[0][1:])
        goal_wps = [Pose2D(w['x'], w['y'], w['theta']) for w in event['goal']['waypoints']]
        wps = [start] + goal_wps
        label = event.get('label', 'goal')
        record = {
            'path': label, 'controller': event['goal'].get('controller') or 'default',
            'noise': mission.get('noise', ''), 'seed': mission.get('seed', 0), 'robot': robot,
            'reached': event.get('outcome') == 'succeeded',
            'duration_s': (event['end_ns'] - event['start_ns']) * 1e-9,
            'waypoints': [[p.x, p.y, p.theta] for p in wps],
            'odom': rel(odom), 'truth': rel(truth), 'wheel_speeds': rel(wheels),
        }
        record['odom_max_deviation_m'], record['odom_rmse_m'] = cross_track_figures(record['odom'], wps)
        record['max_deviation_m'], record['rmse_m'] = cross_track_figures(record['truth'], wps)
        last = truth[-1] if truth else odom[-1]
        record['final_position_error_m'] = math.hypot(last[1] - goal_wps[-1].x,
                                                      last[2] - goal_wps[-1].y)
        records.append(record)
    return records


def tracking_table(records: list[dict]) -> str:
    """Markdown: Table 5.1 beside our runs (max deviation and RMSE, odometry and ground truth)."""
    lines = ['| path | controller | robot | reached | duration (s) | max dev. odom (cm) | '
             'RMSE odom (cm) | max dev. truth (cm) | RMSE truth (cm) | paper max dev. (cm) | '
             'paper RMSE (cm) |', '|' + '---|' * 11]
    for r in records:
        paper = PAPER_TABLE_5_1.get(r['path'], (None, None))
        fmt = lambda v: '-' if v is None else f'{v:.3g}'  # noqa: E731
        lines.append(
            f"| {r['path']} | {r['controller']} | {r.get('robot', 'sim')} | "
            f"{'yes' if r['reached'] else 'no'} | {r['duration_s']:.1f} | "
            f"{r['odom_max_deviation_m'] * 100:.3g} | {r['odom_rmse_m'] * 100:.3g} | "
            f"{r['max_deviation_m'] * 100:.3g} | {r['rmse_m'] * 100:.3g} | "
            f"{fmt(paper[0])} | {fmt(paper[1])} |")
    return '\n'.join(lines)


def write_report(out_dir: str | Path, records: list[dict], mission: dict | None = None,
                 extra_sections: list[str] | None = None) -> Path:
    """Figures (PNG) and report.md into ``out_dir``; returns the report's path."""
    out = Path(out_dir)
    figures = out / 'figures'
    parts = ['# omnifleet run report', '']
    if mission:
        parts += [f"Run of {mission.get('started', '?')}: noise profile `{mission.get('noise', '?')}`, "
                  f"seed {mission.get('seed', '?')}, {len(mission.get('events', []))} goals; "
                  f"wall time {mission.get('wall_time_s', 0):.0f} s.", '']
    parts += ['## Tracking against the paper (Table 5.1)', '',
              'Cross-track deviation from the segment between the previous and the current target '
              'waypoint, every sample; "odom" is what the robot believed (what the paper measured), '
              '"truth" the simulator\'s ground truth. The paper\'s RMSE figures are implausibly '
              'small beside its maxima; ours are computed over all samples.', '',
              tracking_table(records), '']
    for r in records:
        name = f"{r['path']}_{r['controller']}_{r.get('robot', 'sim')}".replace('/', '_')
        files = plot_run(r, figures, prefix=name)
        parts += [f"### {r['path']} with {r['controller']} ({r.get('robot', 'sim')})", '']
        parts += [f'![{f.stem}](figures/{f.name})' for f in files] + ['']
    if mission and mission.get('events'):
        parts += ['## Events', '', '| # | kind | robot | label | outcome | duration (s) | error |',
                  '|---|---|---|---|---|---|---|']
        for i, e in enumerate(mission['events'], 1):
            duration = (e.get('end_ns', 0) - e['start_ns']) * 1e-9 if e.get('end_ns') else 0.0
            err = (e.get('result') or {}).get('error_msg', '')
            parts.append(f"| {i} | {e['kind']} | {e['robot']} | {e.get('label', '')} | "
                         f"{e.get('outcome', '')} | {duration:.1f} | {err} |")
        parts.append('')
    parts += extra_sections or []
    path = out / 'report.md'
    path.write_text('\n'.join(parts), encoding='utf-8')
    return path
