"""`omnifleet launch --sim-serial`: robots through serial_bridge + simulated STM32s over real ptys,
with link faults; a goal succeeds, and every child process ends with the launcher."""
from __future__ import annotations

import os
import re
import signal

import pytest

pytest.importorskip('rclpy')

from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id  # noqa: E402


@pytest.mark.timeout(240)
def test_launch_sim_serial_with_faults_drives_a_goal():
    domain = unique_domain_id()
    env = ros_env(domain)
    launcher = Process(omnifleet_command('launch', '--sim-serial', '--robots', '2',
                                         '--serial-faults', 'corrupt=0.01,drop=0.01,garbage=0.5'),
                       env, 'launch')
    try:
        launcher.wait_for_line(r'\[launch\] ready: 2 simulated robot', 120)
        started = re.findall(r'started (\S+?)(?:\[(\S+)\])? pid (\d+)', launcher.output)
        pids = [int(pid) for _, _, pid in started]
        kinds = sorted((kind, who) for kind, who, _ in started)
        # one MCU and one bridge per robot (each owns a pty); localization and navigation
        # serve both robots from one process each; one fleet planner and one dock coordinator
        assert kinds == [('dock_coordinator', ''), ('fleet_planner', ''),
                         ('localization', 'robot1-robot2'), ('navigate_server', 'robot1-robot2'),
                         ('serial_bridge', 'robot1'), ('serial_bridge', 'robot2'),
                         ('sim_mcu', 'robot1'), ('sim_mcu', 'robot2')], launcher.output
        links = re.findall(r'on (\S+robot\d\.tty)', launcher.output)
        assert len(set(links)) == 2 and all(os.path.islink(p) for p in set(links))
        goal = ('{waypoints: [{x: 1.05, y: 0.45, theta: 0.3}], max_speed_mps: 0.15, '
                'position_tolerance_m: 0.01, heading_tolerance_rad: 0.03}')
        with Process(omnifleet_command('send-goal', '/robot2/navigate_waypoints',
                                       'omnifleet_interfaces/action/NavigateWaypoints', goal,
                                       '--server-timeout', '30', '--timeout', '60'),
                     env, 'send-goal') as send:
            assert send.wait(90) == 0, send.output_tail()
        os.kill(launcher.pid, signal.SIGTERM)
        assert launcher.wait(30) == 0, launcher.output_tail()
        for pid in pids:
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
        assert not any(os.path.lexists(p) for p in links), 'pty links left behind'
    finally:
        launcher.stop()
