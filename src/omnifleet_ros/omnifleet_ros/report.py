"""Reports from recorded runs: the report's figures and Table 5.1 side by side with the paper.

Inputs: a run directory written by ``scripts/demo`` (``mission.json`` with the goals sent and their
outcomes, ``bag/`` a rosbag2 MCAP recording of every robot's odom, ground_truth and wheel_states),
and/or JSON records of ``omnifleet track --json``. Each navigate goal becomes one tracking record (the
same dictionary ``track --json`` writes: truth, odom, wheel_speeds, waypoints), cut out of the bag by
the goal's start and end time, so recorded and offline runs are measured and drawn by the same code.
No rclpy: bags are read with ``rosbags``. Collisions: every bag's /sim/collisions (the simulator's
contact events, omnifleet_core/sim/contacts.py) are counted and listed beside two ground-truth
checks, the closest approach of two robots and of a robot to a blocked cell or the map's edge.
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


COLLISION_TYPE = 'omnifleet_interfaces/msg/Collision'
COLLISION_KINDS = {0: 'blocked cell', 1: 'map edge', 2: 'robot', 3: 'docking bump'}
_BAGS: dict[tuple[str, float], dict] = {}


def read_bag(bag_dir: str | Path) -> dict:
    """Per topic, the samples: odometry as [t_ns, x, y, theta], joint states as [t_ns, v1, v2, v3],
    collisions as [t_ns, {kind, robot, other, col, row, x, y, speed, description}]. Odometry's t_ns
    is its header stamp (the instant it describes; the recording time where the stamp is zero), in
    time order: the recorder writes what it receives, which in a 20-robot shift came 2-8 s after
    the stamp, unevenly across topics, so two robots' poses at one recording time were seconds
    apart. The others' t_ns is the recording time. A bag is read once per process (cached by path
    and modification time)."""
    key = (str(Path(bag_dir).resolve()), Path(bag_dir).stat().st_mtime)
    if key not in _BAGS:
        _BAGS.clear()
        _BAGS[key] = _read_bag(bag_dir)
    return _BAGS[key]


def _read_bag(bag_dir: str | Path) -> dict:
    streams: dict[str, list] = {}
    with AnyReader([Path(bag_dir)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        wanted = [c for c in reader.connections if c.msgtype in (
            'nav_msgs/msg/Odometry', 'sensor_msgs/msg/JointState', 'nav_msgs/msg/Path',
            'nav_msgs/msg/OccupancyGrid', COLLISION_TYPE)]
        for connection, t_ns, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == 'nav_msgs/msg/Odometry':
                p = msg.pose.pose
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                sample = [stamp or t_ns, p.position.x, p.position.y, _yaw(p.orientation)]
            elif connection.msgtype == 'sensor_msgs/msg/JointState':
                sample = [t_ns, *[float(v) for v in msg.velocity[:3]]]
            elif connection.msgtype == 'nav_msgs/msg/Path':
                sample = [t_ns, [(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]]
            elif connection.msgtype == COLLISION_TYPE:
                sample = [t_ns, {'kind': int(msg.kind), 'robot': msg.robot, 'other': msg.other,
                                 'col': int(msg.col), 'row': int(msg.row), 'x': float(msg.x_m),
                                 'y': float(msg.y_m), 'speed': float(msg.relative_speed_mps),
                                 'description': msg.description}]
            else:
                info = msg.info
                sample = [t_ns, {'width': info.width, 'height': info.height,
                                 'resolution': info.resolution,
                                 'origin': (info.origin.position.x, info.origin.position.y),
                                 'data': list(msg.data)}]
            streams.setdefault(connection.topic, []).append(sample)
    for connection in wanted:
        if connection.msgtype == 'nav_msgs/msg/Odometry' and connection.topic in streams:
            streams[connection.topic].sort(key=lambda sample: sample[0])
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
    bags: dict[str, dict] = {}
    records = []
    for event in mission['events']:
        if event['kind'] != 'navigate' or not event.get('end_ns'):
            continue
        bag = event.get('bag', 'bag')
        if bag not in bags:
            bags[bag] = read_bag(run_dir / bag)
        streams = bags[bag]
        robot = event['robot']
        # The pose the robot followed: the fused estimate when localization ran, else odometry.
        estimate = streams.get(f'/{robot}/localization/pose') or streams.get(f'/{robot}/odom', [])
        odom = _window(estimate, event['start_ns'], event['end_ns'])
        truth_stream = streams.get(f'/{robot}/ground_truth') or _pair_truth(streams, robot, mission)
        truth = _window(truth_stream, event['start_ns'], event['end_ns'])
        # A coupled pair has no wheels of its own: robot_a's three.
        members = _pair_members(robot, mission)
        wheel_topic = f'/{members[0]}/wheel_states' if members else f'/{robot}/wheel_states'
        wheels = _window(streams.get(wheel_topic, []), event['start_ns'], event['end_ns'])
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
        if truth:
            record['max_deviation_m'], record['rmse_m'] = cross_track_figures(record['truth'], wps)
        else:   # no ground truth recorded (e.g. hardware)
            record['max_deviation_m'] = record['rmse_m'] = None
        last = truth[-1] if truth else odom[-1]
        record['final_position_error_m'] = math.hypot(last[1] - goal_wps[-1].x,
                                                      last[2] - goal_wps[-1].y)
        records.append(record)
    return records


def _pair_members(name: str, mission: dict) -> tuple[str, str] | None:
    """(robot_a, robot_b) of the coupled pair ``name`` docked in the run, or None."""
    for event in mission.get('events', []):
        if event.get('kind') == 'dock' and (event.get('result') or {}).get('coupled_name') == name:
            return event['goal'].get('robot_a'), event['goal'].get('robot_b')
    return None


def _pair_truth(streams: dict, name: str, mission: dict) -> list:
    """A coupled pair's ground truth from its members' (the pair's reference point is midway between
    their centres, its heading robot_a's): [t_ns, x, y, theta] per robot_a sample; [] if the run
    docked no pair of that name or its members have no ground truth."""
    import bisect
    members = _pair_members(name, mission)
    if members is None:
        return []
    truth_a = streams.get(f'/{members[0]}/ground_truth', [])
    truth_b = streams.get(f'/{members[1]}/ground_truth', [])
    if not truth_a or not truth_b:
        return []
    times_b = [r[0] for r in truth_b]
    out = []
    for t, x, y, theta in truth_a:
        j = min(bisect.bisect_left(times_b, t), len(truth_b) - 1)
        out.append([t, 0.5 * (x + truth_b[j][1]), 0.5 * (y + truth_b[j][2]), theta])
    return out


def fmt_cm(value_m) -> str:
    return '-' if value_m is None else f'{value_m * 100:.3g}'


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
            f"{fmt_cm(r['max_deviation_m'])} | {fmt_cm(r['rmse_m'])} | "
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
    parts += [] if not records else ['## Tracking against the paper (Table 5.1)', '',
              'Cross-track deviation from the segment between the previous and the current target '
              'waypoint, every sample; "odom" is the pose the robot followed and believed (its '
              'fused estimate when localization runs, else wheel odometry: what the paper '
              'measured), "truth" the simulator\'s ground truth. The paper\'s RMSE figures are implausibly '
              'small beside its maxima; ours are computed over all samples.', '',
              tracking_table(records), '']
    for r in records:
        name = f"{r['path']}_{r['controller']}_{r.get('robot', 'sim')}".replace('/', '_').replace(' ', '_')
        drawable = dict(r, max_deviation_m=(float('nan') if r['max_deviation_m'] is None
                                            else r['max_deviation_m']))
        files = plot_run(drawable, figures, prefix=name)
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


def _truth_at(samples: list, t_ns: int):
    """The last [t, x, y, theta] sample at or before t_ns (or the first one)."""
    best = None
    for sample in samples:
        if sample[0] > t_ns:
            break
        best = sample
    return best or (samples[0] if samples else None)


# robot_b's ground truth at the end of a dock counts as docked within these (the docking goal).
DOCKED_MISALIGNMENT_M = 0.002
DOCKED_HEADING_RAD = math.radians(0.5)
DOCKED_GAP_M = 0.005


def docked_on_truth(streams: dict, event: dict) -> str:
    """'yes' when the ground truth at the end of the dock ``event`` has robot_b at its docked pose
    beside robot_a (across the approach axis <= 2 mm, heading <= 0.5 deg, <= 5 mm from contact),
    'no' when it has not (whatever the dock's result said), '-' without ground truth."""
    from omnifleet_core.docking import DockGeometry
    goal = event['goal']
    ta = _truth_at(streams.get(f"/{goal['robot_a']}/ground_truth", []), event.get('end_ns', 0))
    tb = _truth_at(streams.get(f"/{goal['robot_b']}/ground_truth", []), event.get('end_ns', 0))
    if not ta or not tb:
        return '-'
    e = DockGeometry(goal['mode']).errors_from_poses(Pose2D(*ta[1:]), Pose2D(*tb[1:]))
    ok = (abs(e.misalignment_m) <= DOCKED_MISALIGNMENT_M and abs(e.heading_rad) <= DOCKED_HEADING_RAD
          and abs(e.gap_m) <= DOCKED_GAP_M)
    return 'yes' if ok else 'no'


def warehouse_sections(run_dir: str | Path, mission: dict, bag: str = 'bag_warehouse') -> list[str]:
    """Markdown sections for a fleet run: plans and trajectories on the map, fleet moves, docking,
    and the closest approach between robots (ground truth)."""
    run_dir = Path(run_dir)
    events = [e for e in mission.get('events', []) if e.get('bag') == bag]
    if not events or not (run_dir / bag).exists():
        return []
    streams = read_bag(run_dir / bag)
    robots = sorted({t.split('/')[1] for t in streams if t.endswith('/ground_truth')})
    parts = ['## Warehouse mission', '']
    figure = _warehouse_figure(streams, robots, run_dir / 'figures' / 'warehouse.png')
    if figure:
        parts += ['Planned paths (dashed, every plan the fleet planner published) and the robots\' '
                  'true trajectories (simulator ground truth) on the warehouse map.', '',
                  f'![warehouse](figures/{figure.name})', '']
    moves = [e for e in events if e['kind'] == 'fleet_move']
    if moves:
        parts += ['### Fleet moves', '', '| move | outcome | duration (s) | robot | robot outcome | '
                  'final position error, truth (mm) |', '|---|---|---|---|---|---|']
        for e in moves:
            duration = (e.get('end_ns', e['start_ns']) - e['start_ns']) * 1e-9
            goals = dict(zip(e['goal'].get('robots', []), e['goal'].get('goals', [])))
            for o in (e.get('result') or {}).get('outcomes', []) or [{'name': '-', 'error_msg': ''}]:
                goal = goals.get(o['name'])
                truth = _truth_at(streams.get(f"/{o['name']}/ground_truth", []), e.get('end_ns', 0))
                err = (f'{math.hypot(truth[1] - goal["x"], truth[2] - goal["y"]) * 1000:.1f}'
                       if goal and truth else '-')
                code = o.get('error_code', 0)
                parts.append(f"| {e.get('label', '')} | {e['outcome']} | {duration:.1f} | {o['name']} "
                             f"| {'arrived' if code == 0 else o.get('error_msg', code)} | {err} |")
        parts.append('')
    docks = [e for e in events if e['kind'] == 'dock']
    if docks:
        from omnifleet_core.docking import DockGeometry
        parts += ['### Docking', '', 'Errors of robot_b against its docked pose relative to robot_a at '
                  'latch: as the coordinator measured them (relative-pose sensor) and from the '
                  'simulator\'s ground truth. "Docked on truth": robot_b\'s true pose at the end is '
                  'its docked pose (across the axis <= 2 mm, heading <= 0.5 deg, <= 5 mm from '
                  'contact), whatever the outcome says.', '',
                  '| mode | pair | outcome | retries | time (s) | lateral (mm) | longitudinal (mm) | '
                  'heading (deg) | truth lateral (mm) | truth longitudinal (mm) | truth heading (deg) | '
                  'docked on truth |',
                  '|' + '---|' * 12]
        for e in docks:
            a, b = e['goal']['robot_a'], e['goal']['robot_b']
            mode = 'lateral' if e['goal']['mode'] == 0 else 'longitudinal'
            r = e.get('result') or {}
            ta = _truth_at(streams.get(f'/{a}/ground_truth', []), e.get('end_ns', 0))
            tb = _truth_at(streams.get(f'/{b}/ground_truth', []), e.get('end_ns', 0))
            truth_cols = '- | - | -'
            if ta and tb and e['outcome'] == 'succeeded':
                rel = Pose2D(*tb[1:]).relative_to(Pose2D(*ta[1:]))
                target = DockGeometry(mode).offset_at(0.0)
                dx, dy = rel.x - target.x, rel.y - target.y
                lateral, longitudinal = (dx, dy) if mode == 'lateral' else (dy, dx)
                truth_cols = (f'{lateral * 1000:.2f} | {longitudinal * 1000:.2f} | '
                              f'{math.degrees(rel.theta):.2f}')
            duration = (e.get('end_ns', e['start_ns']) - e['start_ns']) * 1e-9
            parts.append(f"| {mode} | {a}+{b} | {e['outcome']} | {r.get('retries', '-')} | "
                         f"{duration:.1f} | {r.get('lateral_error_m', 0) * 1000:.2f} | "
                         f"{r.get('longitudinal_error_m', 0) * 1000:.2f} | "
                         f"{math.degrees(r.get('heading_error_rad', 0)):.2f} | {truth_cols} | "
                         f"{docked_on_truth(streams, e)} |")
        parts.append('')
    gap, pair = _closest_approach(streams, robots, events)
    if gap is not None:
        parts += [f'Closest approach of two robots not docked to each other (ground truth, centre '
                  f'to centre): **{gap * 1000:.0f} mm** ({pair[0]} and {pair[1]}); robots touch at '
                  f'300 mm.', '']
    return parts


def _coupled_windows(events: list[dict]) -> list[tuple[set, int, int]]:
    windows, open_docks = [], {}
    for e in events:
        if e['kind'] == 'dock' and e.get('outcome') == 'succeeded':
            name = (e.get('result') or {}).get('coupled_name', '')
            open_docks[name] = ({e['goal']['robot_a'], e['goal']['robot_b']}, e['start_ns'])
        elif e['kind'] == 'undock' and e['robot'] in open_docks:
            members, start = open_docks.pop(e['robot'])
            windows.append((members, start, e.get('end_ns', 0)))
    for members, start in open_docks.values():
        windows.append((members, start, 2 ** 62))
    return windows


def _closest_approach(streams: dict, robots: list[str], events: list[dict], windows=None):
    """Smallest centre distance between two robots sampled at 10 Hz, pairs while docked excepted
    (``windows``: [(members, start_ns, end_ns)], else the dock and undock events')."""
    import numpy as np
    tracks = {r: np.array(streams.get(f'/{r}/ground_truth', []), dtype=float) for r in robots}
    tracks = {r: t for r, t in tracks.items() if len(t)}
    if len(tracks) < 2:
        return None, None
    t0 = max(t[0, 0] for t in tracks.values())
    t1 = min(t[-1, 0] for t in tracks.values())
    times = np.arange(t0, t1, 1e8)
    pos = {r: (np.interp(times, t[:, 0], t[:, 1]), np.interp(times, t[:, 0], t[:, 2]))
           for r, t in tracks.items()}
    windows = _coupled_windows(events) if windows is None else windows
    best, best_pair = None, None
    names = sorted(pos)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            d = np.hypot(pos[a][0] - pos[b][0], pos[a][1] - pos[b][1])
            mask = np.ones_like(d, dtype=bool)
            for members, start, end in windows:
                if {a, b} <= members:
                    mask &= ~((times >= start - 5e9) & (times <= end + 5e9))
            if mask.any():
                m = float(d[mask].min())
                if best is None or m < best:
                    best, best_pair = m, (a, b)
    return best, best_pair


def _map_of(streams: dict):
    """The last /map of the bag as a Grid, or None."""
    from omnifleet_core.planning.grid import Grid
    grids = streams.get('/map')
    if not grids:
        return None
    info = grids[-1][1]
    return Grid.from_occupancy(info['width'], info['height'], info['data'], info['resolution'])


def _closest_to_map(streams: dict, robots: list[str]):
    """(gap [m], robot): the smallest gap between a robot's footprint and a blocked cell or the map's
    edge over its ground truth (negative: overlap), or (None, None) without a /map."""
    from omnifleet_core.robot import DEFAULT_ROBOT
    from omnifleet_core.sim.contacts import map_clearance
    grid = _map_of(streams)
    best, who = None, None
    for robot in robots if grid is not None else []:
        truth = streams.get(f'/{robot}/ground_truth', [])
        if truth:
            gap = float(map_clearance(grid, [t[1] for t in truth], [t[2] for t in truth],
                                      DEFAULT_ROBOT.footprint_radius_m, horizon_m=1.0).min())
            if best is None or gap < best:
                best, who = gap, robot
    return best, who


def collision_sections(run_dir: str | Path, bags: list[str],
                       events: list[dict] = ()) -> tuple[list[str], list[dict]]:
    """Markdown of the run's collisions (each bag's /sim/collisions) and the ground-truth checks;
    and the collisions (dicts with the bag name and the time from the bag's start [s])."""
    run_dir = Path(run_dir)
    found, checks = [], []
    for bag in bags:
        if not (run_dir / bag).exists():
            continue
        streams = read_bag(run_dir / bag)
        starts = [v[0][0] for v in streams.values() if v]
        t0 = min(starts) if starts else 0
        for t_ns, c in streams.get('/sim/collisions', []):
            found.append(dict(c, bag=bag, t_s=(t_ns - t0) * 1e-9))
        robots = sorted({t.split('/')[1] for t in streams if t.endswith('/ground_truth')})
        gap, pair = _closest_approach(streams, robots, [e for e in events if e.get('bag') == bag])
        if gap is not None:
            checks.append(f'{bag}: closest approach of two robots not docked to each other '
                          f'{gap * 1000:.0f} mm ({pair[0]} and {pair[1]}; they touch at 300 mm)')
        clearance, robot = _closest_to_map(streams, robots)
        if clearance is not None:
            checks.append(f'{bag}: closest approach of a robot\'s footprint to a blocked cell or the '
                          f'map\'s edge {clearance * 1000:.0f} mm ({robot}; 0 = touching)')
    parts = ['## Collisions', '',
             f'**{len(found)} collision(s)** in simulation: the simulator\'s contact events '
             '(/sim/collisions: a robot\'s footprint against a blocked cell, the map\'s edge or '
             'another robot; a latched pair excepted, a missed dock counted).', '']
    if found:
        parts += ['| bag | time (s) | kind | what | closing speed (m/s) |', '|---|---|---|---|---|']
        for c in found:
            parts.append(f"| {c['bag']} | {c['t_s']:.1f} | {COLLISION_KINDS.get(c['kind'], c['kind'])} "
                         f"| {c['description']} | {c['speed']:.3f} |")
        parts.append('')
    if checks:
        parts += ['Ground truth (the robots\' true poses, sampled as recorded):', '']
        parts += [f'- {line}' for line in checks] + ['']
    return parts, found


def _warehouse_figure(streams: dict, robots: list[str], path: Path) -> Path | None:
    grids = streams.get('/map')
    if not grids:
        return None
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    info = grids[-1][1]
    w, h, res = info['width'], info['height'], info['resolution']
    occ = np.array(info['data'], dtype=float).reshape(h, w)
    fig, ax = plt.subplots(figsize=(10, 10 * h / max(w, 1) + 1.5))
    ox, oy = info['origin']
    ax.imshow(np.where(occ > 50, 0.25, 1.0), cmap='gray', vmin=0, vmax=1, origin='lower',
              extent=(ox, ox + w * res, oy, oy + h * res))
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for i, robot in enumerate(robots):
        c = colours[i % len(colours)]
        for _t, points in streams.get(f'/{robot}/plan', []):
            if points:
                ax.plot([p[0] for p in points], [p[1] for p in points], '--', color=c, lw=1.0,
                        alpha=0.6)
        truth = streams.get(f'/{robot}/ground_truth', [])
        if truth:
            ax.plot([s[1] for s in truth], [s[2] for s in truth], color=c, lw=1.6, label=robot)
            ax.plot(truth[0][1], truth[0][2], 'o', color=c, ms=7)
            ax.plot(truth[-1][1], truth[-1][2], 's', color=c, ms=6)
    ax.set_xlabel('x [m] (map frame)')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal')
    ax.legend(loc='upper right', fontsize=8)
    ax.set_title('Warehouse mission: plans (dashed) and true trajectories (o start, square end)')
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return path


def shift_pair_windows(shift: dict) -> list[tuple[set, int, int]]:
    """The times each pair task's two robots may touch: while both served it (from the first
    feedback naming them until it ended), as (members, start_ns, end_ns) on the bag's clock."""
    out = []
    for r in shift['records']:
        if r['needs_pair'] and r['busy']:
            members = {b[0] for b in r['busy']}
            if len(members) >= 2:
                start = min(b[1] for b in r['busy'])
                end = max(b[2] for b in r['busy'])
                out.append((members, shift['start_ns'] + int(start * 1e9),
                            shift['start_ns'] + int(end * 1e9)))
    return out


def shift_closest_approach(streams: dict, shift: dict):
    """(gap [m], (robot, robot)) on ground truth over the bag, pairs serving a pair task together
    excepted (5 s margin either side, as for the demo's docks)."""
    robots = sorted({t.split('/')[1] for t in streams if t.endswith('/ground_truth')})
    return _closest_approach(streams, robots, [], windows=shift_pair_windows(shift))


def shift_sections(run_dir: str | Path, shift: dict, bag: str = 'bag_shift') -> list[str]:
    """Markdown and plots of a shift (``scripts/demo --shift``): throughput over time, latency
    distribution, utilisation, closest approach (ground truth from the bag), every task's outcome."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    run_dir = Path(run_dir)
    fig_dir = run_dir / 'figures'
    fig_dir.mkdir(parents=True, exist_ok=True)
    f = shift['figures']
    parts = ['## Shift', '',
             f"{len(shift['robots'])} robots on `{shift['map']}` for {shift['minutes']:g} min of task "
             f"arrivals (seed {shift['seed']}, {shift['rate_per_min']:g} tasks/min, "
             f"{shift['pair_share'] * 100:.0f} % needing a pair), then up to {shift['drain_s']:.0f} s "
             f"for the open tasks to end; {f['span_s']:.0f} s in all. Load average "
             f"{shift.get('load_before', '?')} before, {shift.get('load_after', '?')} after.", '',
             '| sent | accepted | rejected | delivered | failed | canceled | open at the end | pair tasks '
             '(delivered) | throughput [tasks/min] | latency p50 / p90 / max [s] |',
             '|---|---|---|---|---|---|---|---|---|---|',
             f"| {f['sent']} | {f['accepted']} | {f['rejected']} | {f['delivered']} | {f['failed']} "
             f"| {f['canceled']} | {f['open']} | {f['pair_tasks']} ({f['pair_delivered']}) | "
             f"{f['throughput_per_min']:.2f} | {f['latency_p50_s']:.1f} / {f['latency_p90_s']:.1f} / "
             f"{f['latency_max_s']:.1f} |", '',
             'Latency: from the task\'s acceptance to its delivery (delivered tasks). Throughput: '
             'tasks delivered over the whole span.', '']
    per_min = f['delivered_per_minute']
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.bar([i + 0.5 for i in range(len(per_min))], per_min, width=0.9)
    ax.set_xlabel('minute of the shift')
    ax.set_ylabel('tasks delivered')
    ax.set_title('Throughput over time')
    fig.savefig(fig_dir / 'shift_throughput.png', dpi=100, bbox_inches='tight')
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3))
    if f['latency_s']:
        ax.hist(f['latency_s'], bins=min(30, max(5, len(f['latency_s']) // 2)))
    ax.set_xlabel('latency, accepted -> delivered [s]')
    ax.set_ylabel('tasks')
    ax.set_title('Task latency')
    fig.savefig(fig_dir / 'shift_latency.png', dpi=100, bbox_inches='tight')
    plt.close(fig)
    parts += ['![throughput](figures/shift_throughput.png)', '',
              '![latency](figures/shift_latency.png)', '',
              'Tasks delivered per minute: ' + ', '.join(str(n) for n in per_min) + '.', '',
              '### Utilisation', '', 'Share of the span each robot served a task (from the '
              'feedback naming it on its way to a pick-up until the task ended or was re-queued).', '',
              '| robot | busy |', '|---|---|']
    parts += [f'| {r} | {u * 100:.0f} % |' for r, u in f['utilisation'].items()] + ['']
    gap, pair = None, None
    if (run_dir / bag).exists():
        streams = read_bag(run_dir / bag)
        gap, pair = shift_closest_approach(streams, shift)
        shift['truth_rate_hz'] = {t.split('/')[1]: (len(v) - 1) / ((v[-1][0] - v[0][0]) * 1e-9)
                                  for t, v in streams.items()
                                  if t.endswith('/ground_truth') and len(v) > 1 and v[-1][0] > v[0][0]}
        figure = _warehouse_figure(streams, sorted(shift['robots']), fig_dir / 'shift_map.png')
        if figure:
            parts += ['![shift](figures/shift_map.png)', '']
    if gap is not None:
        parts += [f'Closest approach of two robots (ground truth, centre to centre; the two robots '
                  f'of a pair task excepted while they served it): **{gap * 1000:.0f} mm** '
                  f'({pair[0]} and {pair[1]}); robots touch at 300 mm.', '']
    parts += ['### Every task', '', '| task | pair | sent [s] | outcome | robots | attempts | '
              'latency [s] | reason |', '|---|---|---|---|---|---|---|---|']
    for r in shift['records']:
        outcome = (r['state'] or 'open') if r['accepted'] else 'rejected'
        reason = r['error_msg'] if r['accepted'] else r['rejected_reason']
        latency = (f"{r['ended_s'] - r['accepted_s']:.1f}" if r['state'] == 'delivered' else '-')
        parts.append(f"| {r['name']} | {'yes' if r['needs_pair'] else ''} | {r['sent_s']:.1f} | "
                     f"{outcome} | {', '.join(r['robots']) or '-'} | {r['attempts']} | {latency} | "
                     f"{reason.replace('|', '/')} |")
    parts.append('')
    if f['unaccounted']:
        parts += [f"**Unaccounted** (open at the end, canceled, or failed without a reason): "
                  f"{', '.join(f['unaccounted'])}", '']
    shift['closest_approach_m'] = gap
    shift['closest_pair'] = list(pair) if pair else None
    return parts
