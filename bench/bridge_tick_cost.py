"""CPU per simulator tick of one mock_bridge process hosting N driving robots, with its restart state
file written at every tick (the bridge before STATE_PERIOD_S), at STATE_PERIOD_S when it changed (the
bridge now), and with no state file; A/B/C in one process, in interleaved blocks, so the three share
the machine's load of the moment (compare the ratios, not the absolute figures).

The node runs in this process (no executor): each tick is the timer callback called directly, every
20 ms, with every robot's cmd_vel fresh (every robot turning on the spot, 1 m apart, no map: the world
changes at every tick and nothing touches). Nothing
subscribes, so no message is built for a subscriber (as with the launcher's ground truth).

Then the bridge's gyro path on its own (FleetSensors at 20 ms steps, the same plants): every 200 Hz
gyro sample queued as a GyroSample and summed by the caller (the bridge before ``gyro_means``) against
the samples summed in numpy as they are drawn (``gyro_means=True``, the bridge now).

    python3 bench/bridge_tick_cost.py --robots 25 --blocks 6 --ticks 100
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import rclpy

from omnifleet_core.estimation.measurements import GyroSample
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.sim import FleetPlant
from omnifleet_core.sim.sensors import FleetSensors
from omnifleet_ros import mock_bridge
from omnifleet_ros.testing import unique_domain_id


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', type=int, default=25)
    parser.add_argument('--blocks', type=int, default=6)
    parser.add_argument('--ticks', type=int, default=100, help='ticks per block and variant')
    args = parser.parse_args(argv)
    shm = '/dev/shm' if os.access('/dev/shm', os.W_OK) else None     # where the launcher puts it
    state_dir = tempfile.mkdtemp(prefix='bridge-tick-cost-', dir=shm)
    state_file = os.path.join(state_dir, 'mock_bridge.json')
    names = [f'robot{i + 1}' for i in range(args.robots)]
    poses = [v for i in range(args.robots) for v in (0.0, float(i), 0.0)]
    rclpy.init(args=['--ros-args', '-p', f'robots:=[{", ".join(names)}]',
                     '-p', f'initial_poses:={poses}', '-p', f'state_file:={state_file}'],
               domain_id=unique_domain_id())
    node = mock_bridge.MockBridge()
    cmd = (0.0, 0.0, 0.5)           # (linear.x, linear.y, angular.z), as read from a cmd_vel
    period = mock_bridge.STATE_PERIOD_S
    variants = {'state file every tick': (state_file, 0.0),
                f'state file every {period:g} s when changed': (state_file, period),
                'no state file': ('', period)}
    cpu = {v: [] for v in variants}
    try:
        for _ in range(args.blocks):
            for variant, (path, every) in variants.items():
                node.state_file, mock_bridge.STATE_PERIOD_S = path, every
                used = 0.0
                for _ in range(args.ticks):
                    for i in range(args.robots):
                        node.robots[i].bridge.on_cmd_vel(cmd)
                    time.sleep(0.02)
                    t0 = time.process_time()
                    node._tick()
                    used += time.process_time() - t0
                cpu[variant].append(used / args.ticks)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    base = statistics.median(cpu['state file every tick'])
    print(f'{args.robots} robots, {args.blocks} x {args.ticks} ticks per variant, load average '
          f'{os.getloadavg()[0]:.1f} at the end:')
    for variant, values in cpu.items():
        med = statistics.median(values)
        print(f'  {variant}: {1e3 * med:.3f} ms CPU per tick (median of blocks), '
              f'{100 * med * 50:.1f} % of a core at 50 Hz, {med / base:.2f} x every tick')
    gyro_paths(args.robots, args.blocks, args.ticks)
    return 0


def gyro_paths(n: int, blocks: int, ticks: int) -> None:
    def fleet():
        plant = FleetPlant([Pose2D(0.0, float(i), 0.0) for i in range(n)], 'realistic', seed=1)
        for i in range(n):
            plant.command(i, inverse_kinematics(0.0, 0.0, 0.5))
        return plant
    queued_plant, summed_plant = fleet(), fleet()
    queued = FleetSensors(queued_plant, encoder_rate_hz=0.0)
    summed = FleetSensors(summed_plant, encoder_rate_hz=0.0, gyro_means=True)

    def before():
        queued_plant.step(0.02)
        for i in range(n):
            angle = period = 0.0
            for m in queued.take(i):
                if isinstance(m, GyroSample):
                    angle += m.rate_rad_s * m.period_s
                    period += m.period_s

    def now():
        summed_plant.step(0.02)
        for i in range(n):
            summed.take(i)
            summed.take_gyro_mean(i)
    cpu = {'queued samples (before)': [], 'gyro_means (now)': []}
    for _ in range(blocks):
        for variant, step in zip(cpu, (before, now)):
            t0 = time.process_time()
            for _ in range(ticks):
                step()
            cpu[variant].append((time.process_time() - t0) / ticks)
    base = statistics.median(cpu['queued samples (before)'])
    print(f'plant step + gyro path, {n} robots, 20 ms steps, load average {os.getloadavg()[0]:.1f}:')
    for variant, values in cpu.items():
        med = statistics.median(values)
        print(f'  {variant}: {1e3 * med:.3f} ms CPU per tick, {med / base:.2f} x before')


if __name__ == '__main__':
    raise SystemExit(main())
