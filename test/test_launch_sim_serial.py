"""`omnifleet launch --sim-serial`: every robot through its own bridge (serial driver), pty and simulated STM32
running the firmware's C, all in one simulated world, with link faults (1 % corrupt and 1 % dropped
frames each way, bursts of garbage toward the hosts at 0.5 per second). Judged on the world's ground truth (/robotN/ground_truth), never on what the system
says of itself:
  * robot2 docks to robot1 laterally: the dock coordinator's fine stage drives robot2 through its
    firmware, the latch actuator is the MCU's output and its switch the MCU's input; on ground truth
    robot2 is latched at its docked pose (within the docking goals' 2 mm and 0.5 deg);
  * the pair undocks: on ground truth the two robots come apart;
  * one world process and one bridge per robot, and every child process ends with the launcher."""
from __future__ import annotations

import math
import os
import re
import signal

import pytest
import yaml

pytest.importorskip('rclpy')

from action_msgs.msg import GoalStatus  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from omnifleet_interfaces.action import Dock, Undock  # noqa: E402

from omnifleet_core.docking import DockGeometry, DockMode  # noqa: E402
from omnifleet_core.fleet.scenario import DEFAULT_MAP  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_ros.conversions import odometry_to_pose  # noqa: E402
from omnifleet_ros.ros_session import RosSession  # noqa: E402
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id  # noqa: E402

pytestmark = pytest.mark.timeout(300)
ROBOTS = ('robot1', 'robot2')
DEG = math.pi / 180
# robot1 in the aisle of row 4 facing -y: robot2, docking on its +y side, ends on its +x side, along
# the aisle (as in test_pair_in_fleet).
STARTS = {'robot1': (2.75, 2.25, -math.pi / 2), 'robot2': (3.75, 2.25, -math.pi / 2)}


class TruthClient(RosSession):
    """Ground truth of every robot and the /fleet/dock and /fleet/undock clients."""

    def __init__(self, domain: int):
        super().__init__('sim_serial_probe', domain, spin_period_s=0.02)
        self.truth: dict[str, Pose2D] = {}
        self.dock = self.action_client(Dock, '/fleet/dock')
        self.undock = self.action_client(Undock, '/fleet/undock', watch_rejections=False)
        for r in ROBOTS:
            self.node.create_subscription(Odometry, f'/{r}/ground_truth',
                                          lambda m, r=r: self.truth.__setitem__(r, odometry_to_pose(m)), 20)

    def run(self, client, goal, timeout_s: float):
        handle = self.spin_until(client.send_goal_async(goal), 20, 'goal response')
        assert handle.accepted, self.rejection_reason(goal)
        return self.spin_until(handle.get_result_async(), timeout_s, 'result')


@pytest.fixture(scope='module')
def launched(tmp_path_factory):
    domain = unique_domain_id()
    env = ros_env(domain)
    scenario = tmp_path_factory.mktemp('serial') / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({
        'map': str(DEFAULT_MAP), 'cell_size_m': 0.5,
        'robots': [{'name': n, 'start': {'x': x, 'y': y, 'theta': t}} for n, (x, y, t) in STARTS.items()]}))
    launcher = Process(omnifleet_command('launch', '--sim-serial', '--scenario', str(scenario),
                                         '--serial-faults', 'corrupt=0.01,drop=0.01,garbage=0.5'),
                       env, 'launch')
    client = None
    try:
        launcher.wait_for_line(r'\[launch\] ready: 2 simulated robot', 120)
        client = TruthClient(domain)
        client.spin_while_not(lambda: len(client.truth) == len(ROBOTS) and client.dock.server_is_ready(),
                              60, lambda: f'ground truth of {sorted(client.truth)} and /fleet/dock')
        yield env, launcher, client
    finally:
        if client is not None:
            client.close()
        launcher.stop()


def test_serial_robots_dock_and_undock_on_ground_truth(launched):
    _env, launcher, client = launched
    response = client.run(client.dock, Dock.Goal(robot_a='robot1', robot_b='robot2',
                                                 mode=Dock.Goal.MODE_LATERAL), 180)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    assert response.result.coupled_name == 'robot1_robot2'
    client.spin_for(0.5)
    e = DockGeometry(DockMode.LATERAL).errors_from_poses(client.truth['robot1'], client.truth['robot2'])
    print(f'\nlatched through the firmware: ground truth misalignment {e.misalignment_m * 1000:+.2f} mm, '
          f'gap {e.gap_m * 1000:+.2f} mm, heading {math.degrees(e.heading_rad):+.3f} deg')
    assert abs(e.misalignment_m) <= 0.002 and abs(e.heading_rad) <= 0.5 * DEG, e
    assert abs(e.gap_m) <= 0.005, e
    assert re.search(r'robot2: latched to robot1 \(true errors', launcher.output), launcher.output_tail()
    latched = client.truth['robot1'].distance_to(client.truth['robot2'])
    response = client.run(client.undock, Undock.Goal(coupled_name='robot1_robot2', separation_m=0.15), 120)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    client.spin_for(0.5)
    apart = client.truth['robot1'].distance_to(client.truth['robot2'])
    assert apart > latched + 0.1, (latched, apart)


def test_one_world_one_bridge_per_robot_and_every_child_ends(launched):
    _env, launcher, client = launched
    started = re.findall(r'started (\S+?)(?:\[(\S+)\])? pid (\d+)', launcher.output)
    pids = [int(pid) for _, _, pid in started]
    kinds = sorted((kind, who) for kind, who, _ in started)
    # one world (both robots' plants and MCUs) and one bridge per robot (each on its own pty);
    # localization and navigation serve both robots from one process each; one fleet planner, one
    # dock coordinator and one task dispatcher
    assert kinds == [('bridge', 'robot1'), ('bridge', 'robot2'), ('dock_coordinator', ''),
                     ('fleet_planner', ''), ('localization', 'robot1-robot2'),
                     ('navigate_server', 'robot1-robot2'), ('sim_world', 'robot1-robot2'),
                     ('task_dispatcher', '')], launcher.output
    links = set(re.findall(r'its STM32 on (\S+robot\d\.tty)', launcher.output))
    assert len(links) == 2 and all(os.path.islink(p) for p in links), launcher.output
    os.kill(launcher.pid, signal.SIGTERM)
    assert launcher.wait(30) == 0, launcher.output_tail()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert not any(os.path.lexists(p) for p in links), 'pty links left behind'
