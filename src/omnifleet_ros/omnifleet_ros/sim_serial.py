"""The launcher's ``--sim-serial`` robots: per robot a ``sim_mcu`` (the plant behind a simulated STM32
on a pty) and a ``serial_bridge`` on that pty, instead of ``mock_bridge``. The topics above the bridge
are the same (cmd_vel, odom, wheel_states; ground_truth from sim_mcu), so navigate_server and the fleet
are unchanged. These robots have no docking sensors (no latch switch on the simulated MCU, no
dock_sensor): the dock coordinator refuses to dock them, saying so. ``--serial-faults`` is the LinkFaults spec, e.g. ``corrupt=0.01,drop=0.01,garbage=0.5``.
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
                          cell_size_m: float = 0.5) -> list:
    """ChildSpecs for ``sim_mcu`` + ``serial_bridge`` of every robot (one pair per robot); each
    simulated robot collides with the blocked cells and the edge of ``map_path`` (if given)."""
    from omnifleet_ros.supervisor import ChildSpec
    faults = getattr(args, 'serial_faults', '') or ''
    LinkFaults.parse(faults)        # a bad spec fails here, naming the key, before anything starts
    link_dir = Path(tempfile.mkdtemp(prefix='omnifleet-serial-'))
    atexit.register(shutil.rmtree, link_dir, True)
    specs = []
    for i, name in enumerate(names):
        link = link_dir / f'{name}.tty'
        pose = _ros_list(float(c) for c in poses[name])
        argv = [sys.executable, '-m', 'omnifleet_ros.sim_mcu', '--ros-args', '-r', f'__ns:=/{name}',
                '-p', f'link:={link}', '-p', f'noise_profile:={args.noise}',
                '-p', f'seed:={args.seed + i}', '-p', f'initial_pose:={pose}']
        if map_path:
            argv += ['-p', f'map:={map_path}', '-p', f'cell_size_m:={float(cell_size_m)}']
        if faults:                  # an empty `-p faults:=` is not a valid ROS argument
            argv += ['-p', f'faults:={faults}']
        specs.append(ChildSpec(
            f'sim_mcu[{name}]', argv,
            f'simulated STM32 of {name} on {link}' + (f' (faults {faults})' if faults else '')))
        specs.append(ChildSpec(
            f'serial_bridge[{name}]',
            [sys.executable, '-m', 'omnifleet_ros.serial_bridge', '--ros-args', '-r', f'__ns:=/{name}',
             '-p', f'port:={link}', '-p', f'initial_pose:={pose}',
             # The simulated MCU has no latch switch (and no node publishes dock_sensor): the
             # bridge does not claim a latch sensor, and a dock is refused for want of sensors.
             '-p', 'latch_sensor:=false'],
            f'serial bridge of {name}'))
    return specs
