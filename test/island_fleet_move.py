"""A FleetMove client for the split-launch test, run inside the island's fleet namespace.

    island_fleet_move.py ROBOT[,ROBOT...] [--events]

Prints ``ready`` once /fleet/move and every robot's ground truth are seen over DDS, then reads one
JSON goal a line from stdin (``{"goals": [[x, y, theta], ...], "timeout_s": 120}``, one goal per
robot, in the order given; ``"fresh": [ROBOT, ...]``: judge the end on the ground truth of only
these, e.g. while another's link is dark) and answers each with ``result {...}``: the action's status and error,
each robot's outcome, its true pose at the end (the simulator's ground truth, published after the
result: FleetClient.fresh_truth), the closest two robots' true centres came during the move, and
the seconds it took; ``status`` null and ``error`` when no result came within ``timeout_s``.

``--events`` also prints, as they arrive (T: receive time on time.monotonic(), which every namespace
shares): ``feedback T NAME=STATE ...`` for each FleetMove feedback, ``modes T NAME=MODE ...`` for
each /fleet/robot_modes message, and ``plan T NAME COL,ROW ...`` for each /NAME/plan (the fleet's
plan of that robot, one cell per planned timestep).
"""
from __future__ import annotations

import json
import math
import queue
import sys
import threading
import time

from fleet_client import FleetClient
from nav_msgs.msg import Path
from omnifleet_interfaces.msg import RobotModes

from omnifleet_ros.robot_modes import MODES_QOS, MODES_TOPIC

CELL_M = 0.5      # the default warehouse map's cell


def print_events(client: FleetClient, robots: list[str]) -> None:
    def on_feedback(now, feedback) -> None:
        states = ' '.join(f'{r.name}={r.state}' for r in feedback.robots)
        print(f'feedback {now:.4f} {states}', flush=True)

    def on_modes(msg: RobotModes) -> None:
        modes = ' '.join(f'{m.robot}={m.mode}' for m in msg.robots)
        print(f'modes {time.monotonic():.4f} {modes}', flush=True)

    def on_plan(name: str, msg: Path) -> None:
        cells = ' '.join(f'{int(p.pose.position.x // CELL_M)},{int(p.pose.position.y // CELL_M)}'
                         for p in msg.poses)
        print(f'plan {time.monotonic():.4f} {name} {cells}', flush=True)

    client.on_feedback = on_feedback
    client.node.create_subscription(RobotModes, MODES_TOPIC, on_modes, MODES_QOS)
    for name in robots:
        client.node.create_subscription(Path, f'/{name}/plan', lambda m, n=name: on_plan(n, m), 10)


def main() -> int:
    robots = sys.argv[1].split(',')
    client = FleetClient(None, robots)
    if '--events' in sys.argv[2:]:
        print_events(client, robots)
    try:
        client.wait_ready(timeout_s=120.0)
        print('ready', flush=True)
        requests: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [*map(requests.put, sys.stdin), requests.put(None)],
                         daemon=True).start()
        while True:
            try:                    # between goals too, so that the events print as they come
                line = requests.get_nowait()
            except queue.Empty:
                client.executor.spin_once(timeout_sec=0.05)
                continue
            if line is None:        # the end of input
                break
            request = json.loads(line)
            goal = client.goal(robots, request['goals'])
            client.reset_gap()
            start = time.monotonic()
            client.wait_for_servers(60.0)
            for attempt in range(3):
                try:        # a restarted fleet planner: a request sent before its server's reader
                    handle = client.send(goal, timeout_s=10.0)   # matched this client is lost
                    break
                except TimeoutError:
                    print(f'no goal response within 10 s (attempt {attempt + 1}): sent again',
                          flush=True)
            else:
                raise TimeoutError('no goal response to 3 requests')
            answer: dict = {'accepted': bool(handle.accepted)}
            if handle.accepted:
                try:
                    response = client.result(handle, float(request.get('timeout_s', 120.0)))
                except TimeoutError as exc:     # e.g. the fleet planner was killed
                    answer.update(status=None, error=str(exc),
                                  seconds=round(time.monotonic() - start, 2))
                    print('result ' + json.dumps(answer), flush=True)
                    continue
                # Ground truth published after the result (of the robots heard, if given).
                truth = client.fresh_truth(robots=request.get('fresh'))
                r = response.result
                answer.update(
                    status=int(response.status), error_code=int(r.error_code), error_msg=r.error_msg,
                    outcomes={o.name: [int(o.error_code), o.error_msg] for o in r.outcomes})
            else:
                answer['reason'] = client.rejection_reason(goal)
                truth = client.truth
            answer.update(
                seconds=round(time.monotonic() - start, 2),
                truth={n: [p.x, p.y, p.theta] for n, p in truth.items()},
                min_gap_m=client.min_gap_m if math.isfinite(client.min_gap_m) else None,
                min_gap_pair=sorted(client.min_gap_pair) if client.min_gap_pair else None)
            print('result ' + json.dumps(answer), flush=True)
    finally:
        client.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
