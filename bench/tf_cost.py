"""CPU cost of a bridge's /tf per step: one TFMessage for N robots (odom -> base_link and three
wheel joints each), written as CDR bytes by TransformsWriter against built by rclpy and serialized.

    . scripts/env.sh && python3 bench/tf_cost.py [--robots 25] [--repeat 200]

Writes section ``tf_cost`` of bench/RESULTS.md. CPU time (process_time) per step, so a busy machine
slows both sides alike; the load average is recorded beside the figures.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from rclpy.serialization import serialize_message
from tf2_msgs.msg import TFMessage

from omnifleet_core import description
from omnifleet_core.geometry import Pose2D
from omnifleet_ros.tf_publishing import TransformsWriter, transform_stamped

from _results import write_section


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--robots', type=int, default=25)
    parser.add_argument('--repeat', type=int, default=200)
    args = parser.parse_args()
    n = args.robots
    frames = []
    for i in range(n):
        frames.append((f'robot{i}/odom', f'robot{i}/base_link'))
        frames += [(f'robot{i}/base_link', f'robot{i}/{w}_link') for w in description.WHEEL_NAMES]
    rng = np.random.default_rng(1)
    poses = [Pose2D(*rng.uniform(-5, 5, 3)) for _ in range(n)]
    angles = [rng.uniform(-50, 50, 3) for _ in range(n)]

    def transforms():
        for pose, a in zip(poses, angles):
            yield description.planar_transform(pose.x, pose.y, pose.theta)
            for k in range(3):
                yield description.wheel_transform(k, float(a[k]))
    writer = TransformsWriter(frames)
    t0 = time.process_time()
    for _ in range(args.repeat):
        writer.serialize(((1, 2),), transforms())
    ours = (time.process_time() - t0) / args.repeat
    t0 = time.process_time()
    for _ in range(args.repeat):
        serialize_message(TFMessage(transforms=[transform_stamped(p, c, 1, 2, t)
                                                for (p, c), t in zip(frames, transforms())]))
    theirs = (time.process_time() - t0) / args.repeat
    load = os.getloadavg()[0]
    body = f"""## tf_cost: a bridge's /tf per step

`. scripts/env.sh && python3 bench/tf_cost.py --robots {n} --repeat {args.repeat}` (load average
{load:.1f} while it ran). One TFMessage of {4 * n} transforms ({n} robots: odom -> base_link and three
wheel joints each), CPU time per step:

| built by | CPU per step | at 50 Hz |
| --- | --- | --- |
| `TransformsWriter` (CDR bytes from a template) | {ours * 1e6:.0f} us | {ours * 50 * 100:.2f} % of a core |
| rclpy message objects + `serialize_message` | {theirs * 1e6:.0f} us | {theirs * 50 * 100:.2f} % of a core |
"""
    write_section('tf_cost', body)
    print(body)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
