"""Fleet scaling benchmark: how many simulated robots this machine runs in real time, and the latency
from a FleetMove goal to the first wheel motion.

For each executor (the default SingleThreadedExecutor, rclpy's EventsExecutor; see
omnifleet_ros.node_runner) and each fleet size N, the launcher starts N simulated robots on the
default warehouse (realistic plant, fused localization, robots batched per process as the launcher
does by default) and the fleet planner. Then:

* latency: three FleetMove goals of one robot (robot1 one cell down and back), each timed from the
  goal being sent to the first /robot1/wheel_states message with a wheel turning (> 0.05 rad/s);
* load: every robot gets a navigate_waypoints goal at once (2 m along +y and back, 0.2 m/s), so all
  N control loops run (the plant has no collisions; the fleet planner keeps following all N poses).
  Over a window of the run, the periods between successive cmd_vel messages of up to 6 sampled
  robots (the navigate servers' 20 Hz control ticks as seen over DDS) give the control rate and the
  period percentiles; a plain Python 20 Hz sleep loop in its own process, run during the same
  window, is the idle-loop baseline; CPU is the children's user+system time over the window.

"Real time": the sampled robots' mean control rate >= 19 Hz and their p99 period no more than 25 ms
above the idle loop's p99.

    python3 bench/fleet_scaling.py                        # writes bench/RESULTS.md section fleet_scaling
    python3 bench/fleet_scaling.py --robots 10 --executors default --quick   # no RESULTS.md update
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

import rclpy  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from omnifleet_interfaces.action import FleetMove, NavigateWaypoints  # noqa: E402
from omnifleet_interfaces.msg import GoalRejection, Waypoint  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from omnifleet_core.fleet import default_scenario  # noqa: E402
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id  # noqa: E402

PERIOD_S = 0.05
IDLE_LOOP = r'''
import json, sys, time
period, duration = float(sys.argv[1]), float(sys.argv[2])
out, nxt, last = [], time.monotonic() + period, time.monotonic()
end = last + duration
while True:
    time.sleep(max(0.0, nxt - time.monotonic()))
    now = time.monotonic()
    out.append(now - last)
    last = now
    nxt += period
    if now > end:
        break
print(json.dumps(out))
'''


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q * (len(v) - 1))))] if v else math.nan


def cpu_seconds(pids) -> float:
    tick = os.sysconf('SC_CLK_TCK')
    total = 0.0
    for pid in pids:
        try:
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            pass
    return total


class Probe:
    """This benchmark's own ROS node (its own context): cmd_vel of sampled robots, robot1's wheels."""

    def __init__(self, domain: int, names: list[str], sampled: list[str]):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('fleet_scaling_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.cmd_times: dict[str, list[float]] = {n: [] for n in sampled}
        for n in sampled:
            self.node.create_subscription(Twist, f'/{n}/cmd_vel',
                                          lambda _m, n=n: self.cmd_times[n].append(time.monotonic()), 50)
        self.wheel_moving: list[float] = []
        self.failures: list[str] = []
        self.node.create_subscription(JointState, '/robot1/wheel_states', self._on_wheels, 50)
        self.fleet = ActionClient(self.node, FleetMove, '/fleet/move')
        self.rejections: list = []
        self.node.create_subscription(GoalRejection, '/fleet/move/rejections',
                                      self.rejections.append, 10)
        self.nav = {n: ActionClient(self.node, NavigateWaypoints, f'/{n}/navigate_waypoints')
                    for n in names}

    def _on_wheels(self, msg: JointState) -> None:
        if msg.velocity and max(abs(v) for v in msg.velocity) > 0.05:
            self.wheel_moving.append(time.monotonic())

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait(self, future, timeout_s: float):
        end = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > end:
                raise TimeoutError(f'no answer within {timeout_s} s')
            self.executor.spin_once(timeout_sec=0.01)
        return future.result()

    def fleet_move_latency(self, x: float, y: float) -> float:
        goal = FleetMove.Goal(robots=['robot1'], goals=[Waypoint(x=x, y=y, theta=0.0)])
        self.spin_for(1.0)            # the robot is at rest: no wheel motion
        self.wheel_moving.clear()
        # Right after start-up the fleet planner may not have every robot's first (fused) pose yet
        # and refuses the goal with a reason: try again for up to 20 s, then say why.
        end = time.monotonic() + 20.0
        while True:
            self.rejections.clear()
            t0 = time.monotonic()
            handle = self.wait(self.fleet.send_goal_async(goal), 30)
            if handle.accepted:
                break
            self.spin_for(0.5)
            if time.monotonic() > end:
                reason = self.rejections[-1].reason if self.rejections else 'no reason published'
                counts = {t: self.node.count_publishers(t) for t in
                          ('/robot1/odom', '/robot1/localization/pose', '/fleet/move/_action/status')}
                raise RuntimeError(f'FleetMove goal rejected: {reason} (publishers: {counts})')
            self.spin_for(1.5)
        result = handle.get_result_async()
        while not self.wheel_moving and time.monotonic() - t0 < 30:
            self.executor.spin_once(timeout_sec=0.005)
        first = [t for t in self.wheel_moving if t > t0]
        try:
            response = self.wait(result, 60)
            self.failures += [] if response.result.error_code == 0 else [response.result.error_msg[:80]]
        except TimeoutError:
            self.failures.append('no result within 60 s')
            self.wait(handle.cancel_goal_async(), 10)
            self.spin_for(3.0)
        return (first[0] - t0) if first else math.nan

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def load_average() -> float:
    """The machine's 1-minute load average (runnable processes; 2 = both cores busy)."""
    return float(Path('/proc/loadavg').read_text().split()[0])


def kind_of(child: str) -> str:
    """'mock_bridge[robot1-robot25]' -> 'mock_bridge'."""
    return child.split('[')[0]


def run_one(executor: str, n: int, window_s: float, localization: str,
            bridge_hz: float = 50.0) -> dict:
    domain = unique_domain_id()
    env = ros_env(domain, OMNIFLEET_EXECUTOR=executor)
    launcher = Process(omnifleet_command('launch', '--sim', '--robots', str(n), '--noise', 'realistic',
                                         '--localization', localization, '--ready-timeout', '240',
                                         '--bridge-rate', f'{bridge_hz:g}'),
                       env, 'launch')
    row = {'executor': executor, 'robots': n, 'localization': localization, 'bridge_hz': bridge_hz}
    try:
        launcher.wait_for_line(r'\[launch\] ready: ', 300)
        children = {m.group(1): int(m.group(2))
                    for m in re.finditer(r'started (\S+) pid (\d+)', launcher.output)}
        pids = list(children.values())
        row['processes'] = len(pids)
        names = [f'robot{i + 1}' for i in range(n)]
        step = max(1, n // 6)
        sampled = names[::step][:6]
        probe = Probe(domain, names, sampled)
        try:
            end = time.monotonic() + 60
            while not (probe.fleet.server_is_ready() and all(c.server_is_ready() for c in probe.nav.values())):
                if time.monotonic() > end:
                    raise TimeoutError('servers not visible to the probe')
                probe.executor.spin_once(timeout_sec=0.1)
            lat = []
            for x, y in ((0.25, 0.75), (0.25, 0.25), (0.25, 0.75)):
                lat.append(probe.fleet_move_latency(x, y))
            row['latency_s'] = lat
            row['fleet_goal_failures'] = list(probe.failures)
            # Load: every control loop at once.
            starts = default_scenario(n).robots
            start_cpu = None
            handles = []
            for name in names:
                p = starts[name]
                y0 = 0.75 if name == 'robot1' else p.y
                goal = NavigateWaypoints.Goal(
                    waypoints=[Waypoint(x=p.x, y=y0 + 2.0, theta=0.0), Waypoint(x=p.x, y=y0, theta=0.0)],
                    max_speed_mps=0.2)
                handles.append(probe.nav[name].send_goal_async(goal))
            for h in handles:
                if not probe.wait(h, 30).accepted:
                    raise RuntimeError('a navigate goal of the load was rejected')
            # The goals run on; the probe stops taking every robot's 20 Hz feedback (the fleet
            # planner, which sends the navigate goals in operation, still does).
            for client in probe.nav.values():
                client.destroy()
            t_sent = time.monotonic()
            probe.spin_for(3.0)
            idle = subprocess.Popen([sys.executable, '-c', IDLE_LOOP, str(PERIOD_S), str(window_s)],
                                    stdout=subprocess.PIPE, text=True)
            w0 = time.monotonic()
            row['load_start'] = load_average()
            start_cpu = cpu_seconds(pids)
            start_kind = {c: cpu_seconds([pid]) for c, pid in children.items()}
            probe.spin_for(window_s)
            w1 = time.monotonic()
            row['load_end'] = load_average()
            row['cpu_pct'] = 100.0 * (cpu_seconds(pids) - start_cpu) / (w1 - w0)
            kinds: dict[str, float] = {}
            for c, pid in children.items():
                kinds[kind_of(c)] = kinds.get(kind_of(c), 0.0) + 100.0 * (
                    cpu_seconds([pid]) - start_kind[c]) / (w1 - w0)
            row['cpu_by_kind'] = kinds
            idle_out, _ = idle.communicate(timeout=window_s + 30)
            idle_periods = json.loads(idle_out)
            periods, rates = [], []
            for name, times in probe.cmd_times.items():
                ts = [t for t in times if w0 <= t <= w1]
                periods += [b - a for a, b in zip(ts, ts[1:])]
                rates.append((len(ts) - 1) / (w1 - w0) if len(ts) > 1 else 0.0)
            row.update(rate_hz=statistics.mean(rates), rate_min_hz=min(rates),
                       p50_ms=1000 * pct(periods, 0.5), p99_ms=1000 * pct(periods, 0.99),
                       max_ms=1000 * max(periods) if periods else math.nan,
                       idle_p99_ms=1000 * pct(idle_periods, 0.99),
                       idle_max_ms=1000 * max(idle_periods), sampled=sampled,
                       load_start_s=w0 - t_sent)
            row['real_time'] = bool(row['rate_hz'] >= 19.0
                                    and row['p99_ms'] <= row['idle_p99_ms'] + 25.0)
        finally:
            probe.close()
    finally:
        launcher.stop(timeout_s=15)
    return row


def table(rows: list[dict]) -> str:
    head = ('| executor | localization | bridge rate [Hz] | robots | processes | '
            'load avg start / end | '
            'control rate mean / min of sampled [Hz] | '
            'cmd_vel period p50 / p99 / max [ms] | idle loop p99 / max [ms] | CPU [% of one core] | '
            'CPU by process kind [%] | FleetMove -> first wheel motion, 3 goals [ms] | real time |\n'
            '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n')
    lines = []
    for r in rows:
        if 'error' in r:
            lines.append(f'| {r["executor"]} | {r.get("localization", "")} | '
                         f'{r.get("bridge_hz", 50):g} | {r["robots"]} | - | '
                         f'failed: {r["error"]} | | | | | | | no |')
            continue
        lat = ' / '.join(f'{1000 * v:.0f}' for v in r['latency_s'])
        if r.get('fleet_goal_failures'):
            lat += f' ({len(r["fleet_goal_failures"])} goal(s) failed: {r["fleet_goal_failures"][0]})'
        kinds = ', '.join(f'{k.replace("_", " ")} {v:.0f}'
                          for k, v in sorted(r['cpu_by_kind'].items(), key=lambda kv: -kv[1]))
        lines.append(
            f'| {r["executor"]} | {r["localization"]} | {r["bridge_hz"]:g} | {r["robots"]} | '
            f'{r["processes"]} | '
            f'{r["load_start"]:.1f} / {r["load_end"]:.1f} | {r["rate_hz"]:.2f} / '
            f'{r["rate_min_hz"]:.2f} | {r["p50_ms"]:.1f} / {r["p99_ms"]:.1f} / {r["max_ms"]:.1f} | '
            f'{r["idle_p99_ms"]:.1f} / {r["idle_max_ms"]:.1f} | {r["cpu_pct"]:.0f} | {kinds} | {lat} | '
            f'{"yes" if r["real_time"] else "no"} |')
    return head + '\n'.join(lines) + '\n'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', default='10,25,50', help='fleet sizes (default 10,25,50)')
    parser.add_argument('--executors', default='default,events', help='default,events')
    parser.add_argument('--window', type=float, default=15.0, help='load measurement window [s]')
    parser.add_argument('--runs', default='',
                        help='explicit EXECUTOR:N[:LOCALIZATION[:BRIDGE_HZ]] list instead of the '
                             'cross product, e.g. default:50,events:50,events:25:fused,events:50:odom:25')
    parser.add_argument('--localization', default='fused', choices=('fused', 'odom'),
                        help='the launcher\'s --localization (default fused)')
    parser.add_argument('--quick', action='store_true', help='do not write bench/RESULTS.md')
    args = parser.parse_args()
    sizes = [int(s) for s in args.robots.split(',')]
    def parse_run(spec: str):
        parts = spec.split(':')
        return (parts[0], int(parts[1]), parts[2] if len(parts) > 2 else args.localization,
                float(parts[3]) if len(parts) > 3 else 50.0)
    runs4 = ([parse_run(r) for r in args.runs.split(',')] if args.runs
             else [(e, n, args.localization, 50.0) for e in args.executors.split(',') for n in sizes])
    runs = [(e, n, loc) for e, n, loc, _ in runs4]
    if args.runs:
        sizes = sorted({n for _, n, _ in runs})
        args.executors = ','.join(dict.fromkeys(e for e, _, _ in runs))
    rows = []
    for executor, n, localization, bridge_hz in runs4:
        if True:
            t0 = time.monotonic()
            try:
                row = run_one(executor, n, args.window, localization, bridge_hz)
            except (RuntimeError, TimeoutError) as exc:
                row = {'executor': executor, 'robots': n, 'localization': localization,
                       'bridge_hz': bridge_hz, 'error': str(exc).splitlines()[0][:120]}
            rows.append(row)
            print(json.dumps(row), f'({time.monotonic() - t0:.0f} s)', flush=True)
    text = table(rows)
    print(text)
    ok = [r['robots'] for r in rows if r.get('real_time')]
    configs = list(dict.fromkeys((e, loc, hz) for e, _, loc, hz in runs4))
    best = {c: max([r['robots'] for r in rows if r.get('real_time')
                    and (r['executor'], r['localization'], r['bridge_hz']) == c], default=0)
            for c in configs}
    summary = '; '.join(f'{e} executor, {loc} localization, bridges at {hz:g} Hz: '
                        f'{n or "none"} of '
                        f'{sorted({m for e2, m, l2, h2 in runs4 if (e2, l2, h2) == (e, loc, hz)})}'
                        for (e, loc, hz), n in best.items())
    if not args.quick:
        from _results import write_section
        cmd = 'python3 bench/fleet_scaling.py' + (f' --runs {args.runs}' if args.runs else (
            (f' --robots {args.robots}' if args.robots != '10,25,50' else '')
            + (f' --executors {args.executors}' if args.executors != 'default,events' else ''))) \
            + (f' --window {args.window:g}' if args.window != 15.0 else '') \
            + (f' --localization {args.localization}' if args.localization != 'fused' else '')
        body = (f'## fleet_scaling\n\nCommand: `{cmd}` (from a sourced workspace, `. scripts/env.sh`), '
                f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, on the shared 2-core machine; '
                'the load average column is the machine\'s (`/proc/loadavg`, 1 min) at the start and '
                'end of each measurement window, other engineers\' jobs included.\n\n'
                'Launcher: realistic plant, robots batched 25 per process (the launcher default); '
                'the fleet planner following every pose; above 6 robots the dock coordinator '
                'follows no robot until its first dock; ground truth published only while '
                'subscribed (nobody here). Control rate and periods: cmd_vel of up to 6 sampled '
                'robots while all N robots drive (navigate goals to all at once; the probe then '
                'drops its action clients, so the navigate feedback goes to the fleet planner only, '
                'as in operation). Idle loop: a plain Python 20 Hz sleep loop in its own process '
                'during the same window. CPU: user+system time of the launched processes over the '
                'window (200 % = both cores), then split by process kind. Real time: mean rate '
                '>= 19 Hz and p99 period <= idle p99 + 25 ms. Latency: FleetMove of robot1 one cell, '
                'goal sent -> first wheel turning on /robot1/wheel_states (planning, dispatch, the '
                'navigate server, the bridge).'
                f'\n\n{text}\nLargest fleet in real time: {summary}.\n')
        write_section('fleet_scaling', body)
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
