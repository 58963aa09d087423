"""`omnifleet launch --sim-serial`: robots through serial_bridge + simulated STM32s over real ptys,
with link faults. Judged on the simulator's ground truth (/robotN/ground_truth from sim_mcu), never
on what the system says of itself:
  * a dock is refused, naming the missing sensor (these robots have no relative-pose sensor and no
    latch switch), and neither robot moves;
  * a goal brings robot2 within 1 cm of it on ground truth, and every child process ends with the
    launcher."""
from __future__ import annotations

import math
import os
import re
import signal

import pytest

pytest.importorskip('rclpy')

from action_msgs.msg import GoalStatus  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from omnifleet_interfaces.action import Dock  # noqa: E402

from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_ros.conversions import odometry_to_pose  # noqa: E402
from omnifleet_ros.ros_session import RosSession  # noqa: E402
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id  # noqa: E402

pytestmark = pytest.mark.timeout(300)
ROBOTS = ('robot1', 'robot2')
# Along the top aisle, clear of the racks below it (the simulated robots collide with them: at
# y = 0.45 robot2's footprint would reach 10 cm into rack cell (2, 1)).
GOAL = Pose2D(1.05, 0.3, 0.3)


class TruthClient(RosSession):
    """Ground truth of every robot (with a log of all samples) and a /fleet/dock client."""

    def __init__(self, domain: int):
        super().__init__('sim_serial_probe', domain, spin_period_s=0.02)
        self.truth: dict[str, Pose2D] = {}
        self.log: dict[str, list[Pose2D]] = {r: [] for r in ROBOTS}
        self.dock = self.action_client(Dock, '/fleet/dock')
        for r in ROBOTS:
            self.node.create_subscription(Odometry, f'/{r}/ground_truth',
                                          lambda m, r=r: self._on_truth(r, m), 20)

    def _on_truth(self, robot: str, msg: Odometry) -> None:
        pose = odometry_to_pose(msg)
        self.truth[robot] = pose
        self.log[robot].append(pose)


@pytest.fixture(scope='module')
def launched():
    domain = unique_domain_id()
    env = ros_env(domain)
    launcher = Process(omnifleet_command('launch', '--sim-serial', '--robots', '2',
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


def test_dock_without_docking_sensors_is_refused_and_no_robot_moves(launched):
    _env, launcher, client = launched
    before = dict(client.truth)
    for log in client.log.values():
        log.clear()
    goal = Dock.Goal(robot_a='robot1', robot_b='robot2', mode=Dock.Goal.MODE_LATERAL)
    handle = client.spin_until(client.dock.send_goal_async(goal), 20, 'dock goal response')
    if handle.accepted:
        response = client.spin_until(handle.get_result_async(), 60, 'dock result')
        assert response.status == GoalStatus.STATUS_ABORTED, (response.status, response.result)
        reason = response.result.error_msg
        assert response.result.error_code == Dock.Result.INVALID_GOAL and not response.result.coupled_name
    else:
        reason = client.rejection_reason(goal)
    assert 'robot2 has no relative-pose sensor' in reason and '/robot2/dock_sensor' in reason, reason
    client.spin_for(1.0)              # ground truth after the refusal
    # Ground truth: neither robot moved during the whole attempt (sim_mcu publishes it at 20 Hz).
    for r in ROBOTS:
        assert len(client.log[r]) >= 10, (r, len(client.log[r]))
        moved = max(p.distance_to(before[r]) for p in client.log[r])
        turned = max(abs(math.remainder(p.theta - before[r].theta, 2 * math.pi)) for p in client.log[r])
        assert moved < 0.002 and turned < math.radians(0.2), (r, moved, math.degrees(turned))
    assert 'coupled' not in launcher.output, launcher.output_tail()


def test_goal_ends_within_1cm_on_ground_truth_and_every_child_ends(launched):
    env, launcher, client = launched
    started = re.findall(r'started (\S+?)(?:\[(\S+)\])? pid (\d+)', launcher.output)
    pids = [int(pid) for _, _, pid in started]
    kinds = sorted((kind, who) for kind, who, _ in started)
    # one MCU and one bridge per robot (each owns a pty); localization and navigation
    # serve both robots from one process each; one fleet planner, one dock coordinator and one
    # task dispatcher
    assert kinds == [('dock_coordinator', ''), ('fleet_planner', ''),
                     ('localization', 'robot1-robot2'), ('navigate_server', 'robot1-robot2'),
                     ('serial_bridge', 'robot1'), ('serial_bridge', 'robot2'),
                     ('sim_mcu', 'robot1'), ('sim_mcu', 'robot2'), ('task_dispatcher', '')], \
        launcher.output
    links = re.findall(r'on (\S+robot\d\.tty)', launcher.output)
    assert len(set(links)) == 2 and all(os.path.islink(p) for p in set(links))
    start = client.truth['robot2']
    goal = (f'{{waypoints: [{{x: {GOAL.x}, y: {GOAL.y}, theta: {GOAL.theta}}}], max_speed_mps: 0.15, '
            'position_tolerance_m: 0.005, heading_tolerance_rad: 0.03}')
    with Process(omnifleet_command('send-goal', '/robot2/navigate_waypoints',
                                   'omnifleet_interfaces/action/NavigateWaypoints', goal,
                                   '--server-timeout', '30', '--timeout', '60'),
                 env, 'send-goal') as send:
        client.spin_while_not(lambda: send.proc.poll() is not None, 90, 'send-goal to end')
        assert send.wait(5) == 0, send.output_tail()
    client.spin_for(0.5)              # the truth after the stop (sim_mcu publishes it at 20 Hz)
    end = client.truth['robot2']
    error = end.distance_to(GOAL)
    heading = abs(math.remainder(end.theta - GOAL.theta, 2 * math.pi))
    print(f'\nrobot2 through --sim-serial with faults: moved {start.distance_to(GOAL):.3f} m; ground '
          f'truth at the end {error * 1000:.1f} mm, {math.degrees(heading):.2f} deg from the goal')
    # The robot follows its fused estimate (encoders, gyro, floor codes), stopping within the goal's
    # 5 mm and 0.03 rad of it; the truth must be within 1 cm and 3 deg of the goal.
    assert error < 0.01 and heading < math.radians(3.0), (end, GOAL)
    os.kill(launcher.pid, signal.SIGTERM)
    assert launcher.wait(30) == 0, launcher.output_tail()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert not any(os.path.lexists(p) for p in links), 'pty links left behind'
