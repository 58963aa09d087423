"""A FleetMove client for the split-launch test, run inside the island's fleet namespace.

    island_fleet_move.py ROBOT[,ROBOT...]

Prints ``ready`` once /fleet/move and every robot's ground truth are seen over DDS, then reads one
JSON goal a line from stdin (``{"goals": [[x, y, theta], ...], "timeout_s": 120}``, one goal per
robot, in the order given) and answers each with ``result {...}``: the action's status and error,
each robot's outcome, its true pose at the end (the simulator's ground truth, published after the
result: FleetClient.fresh_truth), the closest two robots' true centres came during the move, and
the seconds it took.
"""
from __future__ import annotations

import json
import math
import sys
import time

from fleet_client import FleetClient


def main() -> int:
    robots = sys.argv[1].split(',')
    client = FleetClient(None, robots)
    try:
        client.wait_ready(timeout_s=120.0)
        print('ready', flush=True)
        for line in sys.stdin:
            request = json.loads(line)
            goal = client.goal(robots, request['goals'])
            client.reset_gap()
            start = time.monotonic()
            handle = client.send(goal)
            answer: dict = {'accepted': bool(handle.accepted)}
            if handle.accepted:
                response = client.result(handle, float(request.get('timeout_s', 120.0)))
                truth = client.fresh_truth()         # ground truth published after the result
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
