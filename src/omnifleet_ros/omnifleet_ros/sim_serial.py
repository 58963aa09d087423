"""The launcher's ``--sim-serial`` robots: one simulated world (``mock_bridge`` with ``serial_links``)
in which every robot is driven by its own simulated STM32 running the firmware's C behind its own pty,
and per robot a ``bridge`` with the serial driver on that pty, instead of ``mock_bridge`` driving them
in-process. The topics above the bridges are the same (cmd_vel, odom, wheel_states, imu, latch,
latch_engaged from the bridge; ground_truth, fiducials, dock_sensor from the world), so
navigate_server, the fleet and the dock coordinator are unchanged: the robots meet, collide and dock in that one world, the latch
actuator and switch being the MCU's pins. ``--serial-faults`` is the LinkFaults spec, e.g.
``corrupt=0.01,drop=0.01,garbage=0.5``.
"""
from __future__ import annotations

import atexit
import shutil
import sys
import tempfile
from pathlib import Path

from omnifleet_core.sim.mcu import LinkFaults


def _ros_list(values) -> str:
    return '[' + ', '.join(str(v) for v in values) + ']'


def serial_robot_children(names: list[str], poses: dict, args, map_path: str = '',
                          cell_size_m: float = 0.5, tag: str = '') -> list:
    """ChildSpecs: the world of every robot of ``names`` (one process; each robot's simulated MCU on
    its pty) and one ``bridge`` (serial driver) per robot; the robots collide with the blocked cells and the
    edge of ``map_path`` (if given) and with each other. ``tag``: the world node's name suffix."""
    from omnifleet_ros.supervisor import ChildSpec
    faults = getattr(args, 'serial_faults', '') or ''
    LinkFaults.parse(faults)        # a bad spec fails here, naming the key, before anything starts
    link_dir = Path(tempfile.mkdtemp(prefix='omnifleet-serial-'))
    atexit.register(shutil.rmtree, link_dir, True)
    links = [str(link_dir / f'{name}.tty') for name in names]
    flat = [float(c) for name in names for c in poses[name]]
    tag = tag or (names[0] if len(names) == 1 else f'{names[0]}-{names[-1]}')
    world = [sys.executable, '-m', 'omnifleet_ros.mock_bridge', '--ros-args',
             '-r', f'__node:=sim_world_{tag.replace("-", "_")}', '-p', f'robots:={_ros_list(names)}',
             '-p', f'initial_poses:={_ros_list(flat)}', '-p', f'serial_links:={_ros_list(links)}',
             '-p', f'noise_profile:={args.noise}', '-p', f'seed:={args.seed}',
             '-p', f'publish_rate_hz:={float(getattr(args, "bridge_rate", 50.0))}']
    if map_path:
        world += ['-p', f'map:={map_path}', '-p', f'cell_size_m:={float(cell_size_m)}']
    if faults:                  # an empty `-p serial_faults:=` is not a valid ROS argument
        world += ['-p', f'serial_faults:={faults}']
    specs = [ChildSpec(f'sim_world[{tag}]', world,
                       'simulated world of ' + ', '.join(f'{n} (its STM32 on {link})'
                                                         for n, link in zip(names, links))
                       + (f' (faults {faults})' if faults else ''))]
    for name, link in zip(names, links):
        pose = _ros_list(float(c) for c in poses[name])
        specs.append(ChildSpec(
            f'bridge[{name}]',
            [sys.executable, '-m', 'omnifleet_ros.bridge', '--ros-args', '-r', f'__ns:=/{name}',
             '-p', 'driver:=serial', '-p', f'port:={link}', '-p', f'initial_pose:={pose}']
            + (['-p', f'odom_rate_hz:={float(args.odom_rate)}'] if getattr(args, 'odom_rate', 0.0) else []),
            f'serial bridge of {name}'))
    return specs
