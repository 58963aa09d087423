"""Docking over real DDS between real processes: mock_bridge (4 simulated robots, noise `realistic`),
navigate_server, dock_coordinator. Lateral and longitudinal docks from first-stage errors near
+-10 cm / +-10 deg (each robot_b starts mislocalized, so its planned approach to staging ends off),
a deliberate miss that retries and succeeds, the coupled pair on the 1 m square, undock (each
member's odometry re-seeded from the pair's pose: on the truth again), and both robots moving alone
again. Ground truth comes from the simulator's /<robot>/ground_truth. Each dock
and the whole module: never two nodes driving one robot's cmd_vel at once (CommanderWatch)."""
from __future__ import annotations

import math
import time

import pytest
from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import Dock, NavigateWaypoints, Undock
from omnifleet_interfaces.msg import LatchState, Waypoint
from tf2_msgs.msg import TFMessage

from omnifleet_core.docking import DockGeometry, DockMode
from omnifleet_core.geometry import Pose2D
from omnifleet_core.tracking import drive_compensation_options
from omnifleet_ros.commander_watch import CommanderWatch
from omnifleet_ros.conversions import odometry_to_pose
from omnifleet_ros.params import drive_arguments
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import Process, node_command, ros_env, unique_domain_id

pytestmark = pytest.mark.timeout(400)
DEG = math.pi / 180
ROBOTS = ['robot1', 'robot2', 'robot3', 'robot4']
POSES = [(0.5, 0.5, 0.0), (0.85, 1.15, 0.3), (3.5, 0.5, 0.0), (2.7, 0.9, -0.2)]
# robot2 and robot4 start mislocalized (odometry start minus true start), so that their approach to
# staging ends off by about (robot_a's frame, around the staging pose): robot2 x -8 cm (across its
# approach), y +6 cm, -8.6 deg; robot4 x -5 cm, y +8 cm (across), +8.6 deg.
ODOM_ERRORS = [(0.0, 0.0, 0.0), (0.0543, 0.0027, 0.15), (0.0, 0.0, 0.0), (0.1012, -0.0388, -0.15)]


def _flat(rows):
    return '[' + ', '.join(str(float(v)) for row in rows for v in row) + ']'


class FleetClient(RosSession):
    """Test-side node: dock/undock clients, navigate clients, ground truth and latch states."""

    def __init__(self, domain_id: int):
        super().__init__('docking_test_client', domain_id)
        self.dock = self.action_client(Dock, '/fleet/dock')
        self.undock = self.action_client(Undock, '/fleet/undock', watch_rejections=False)
        self.nav = {r: self.action_client(NavigateWaypoints, f'/{r}/navigate_waypoints',
                                          watch_rejections=False) for r in ROBOTS}
        self.truth: dict[str, Pose2D] = {}
        self.odom: dict[str, Pose2D] = {}
        self.truth_log: dict[str, list[tuple[float, Pose2D]]] = {r: [] for r in ROBOTS}
        self.truth_by_stamp: dict[str, dict[int, Pose2D]] = {r: {} for r in ROBOTS}
        self.latch: dict[str, LatchState] = {}
        self.feedback: list = []
        self.pair_frames: list = []                 # /tf: <a>/base_link -> <pair>/base_link
        self.base_stamps: set[int] = set()          # /tf: stamps of robot1's odom -> base_link
        for r in ROBOTS:
            self.node.create_subscription(Odometry, f'/{r}/ground_truth',
                                          lambda m, r=r: self._on_truth(r, m), 5)
            self.node.create_subscription(Odometry, f'/{r}/odom',
                                          lambda m, r=r: self.odom.__setitem__(r, odometry_to_pose(m)),
                                          1)
            self.node.create_subscription(LatchState, f'/{r}/latch_state',
                                          lambda m, r=r: self.latch.__setitem__(r, m), 10)
        self.commanders = CommanderWatch(self.node, ROBOTS)

    def _on_tf(self, msg: TFMessage) -> None:
        for t in msg.transforms:
            stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
            if t.child_frame_id == 'robot1/base_link':
                self.base_stamps.add(stamp)
            elif t.child_frame_id.endswith('_robot2/base_link'):
                self.pair_frames.append((time.monotonic(), stamp, t))

    def _on_truth(self, robot: str, msg: Odometry) -> None:
        pose = odometry_to_pose(msg)
        self.truth[robot] = pose
        self.truth_log[robot].append((time.monotonic(), pose))
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.truth_by_stamp[robot][stamp] = pose

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        self.spin_while_not(lambda: self.dock.server_is_ready() and self.undock.server_is_ready()
                            and all(c.server_is_ready() for c in self.nav.values())
                            and len(self.truth) == len(ROBOTS)
                            and self.node.count_publishers('/fleet/dock/rejections') > 0,
                            timeout_s, 'dock coordinator or robots not ready over DDS')
        self.spin_for(1.0)

    def send(self, client, goal, timeout_s: float = 10.0):
        self.spin_while_not(client.server_is_ready, timeout_s, f'{client._action_name} not available')
        future = client.send_goal_async(goal, feedback_callback=lambda f: self.feedback.append(
            f.feedback))
        return self.goal_response(future, timeout_s, f'{client._action_name} goal response')

    def result(self, handle, timeout_s: float):
        return self.goal_result(handle, timeout_s)

    def dock_goal(self, a: str, b: str, mode: int) -> Dock.Goal:
        return Dock.Goal(robot_a=a, robot_b=b, mode=mode)


@pytest.fixture(scope='module')
def fleet():
    domain = unique_domain_id()
    env = ros_env(domain)
    robots = '[' + ', '.join(ROBOTS) + ']'
    bridge = Process(node_command('mock_bridge', '-p', f'robots:={robots}',
                                  '-p', f'initial_poses:={_flat(POSES)}',
                                  '-p', f'initial_odom_errors:={_flat(ODOM_ERRORS)}',
                                  '-p', 'noise_profile:=realistic', '-p', 'seed:=3'),
                     env, 'mock_bridge')
    # The drive as the launcher gives it for the mock bridge's realistic open-loop plant (the nodes'
    # defaults are a real robot's closed loop).
    drive = drive_compensation_options('realistic')
    server = Process(node_command('navigate_server', '-p', f'robots:={robots}',
                                  *drive_arguments(drive, 'drive_'),
                                  # the shared test machine stalls processes for up to ~1 s; the
                                  # report's go-to-pose controller copes best with stalled ticks
                                  '-p', 'pose_timeout_s:=2.0', '-p', 'default_controller:=seed'),
                     env, 'navigate_server')
    coordinator = Process(node_command('dock_coordinator', '-p', f'robots:={robots}',
                                       *drive_arguments(drive),
                                       '-p', 'inject_miss_robots:=[robot4]',
                                       '-p', 'pose_timeout_s:=2.0',
                                       '-p', 'default_controller:=seed'), env,
                          'dock_coordinator')
    client = None
    try:
        for p in (bridge, server, coordinator):
            p.wait_for_line(r': ready', 60)
        client = FleetClient(domain)
        client.wait_ready()
        yield client
        client.commanders.check()
    finally:
        if client is not None:
            client.close()
        for p in (coordinator, server, bridge):
            p.stop()
        print('dock_coordinator output:\n' + coordinator.output_tail(60))
        print('mock_bridge output:\n' + bridge.output_tail(30))
        print('navigate_server output:\n' + server.output_tail(30))


def true_errors(fleet: FleetClient, a: str, b: str, mode: DockMode):
    return DockGeometry(mode).errors_from_poses(fleet.truth[a], fleet.truth[b])


def run_dock(fleet: FleetClient, a: str, b: str, mode: DockMode):
    fleet.feedback.clear()
    handle = fleet.send(fleet.dock, fleet.dock_goal(a, b, int(mode)))
    assert handle.accepted
    response = fleet.result(handle, 150)
    feedback = list(fleet.feedback)
    fleet.spin_for(0.5)
    # staging by robot_b's navigate server, the fine stage by the coordinator: never both at once
    assert set(fleet.commanders.movers(b)) <= {'/navigate_server', '/dock_coordinator'}
    fleet.commanders.check()
    return response, feedback


def test_bad_dock_goals_are_rejected_with_a_reason(fleet):
    for goal, reason in [(Dock.Goal(robot_a='robot1', robot_b='robot1', mode=0), 'cannot dock to itself'),
                         (Dock.Goal(robot_a='robot1', robot_b='robot2', mode=5), 'mode: unknown 5'),
                         (Dock.Goal(robot_a='', robot_b='robot2', mode=0), 'both robots must be named')]:
        handle = fleet.send(fleet.dock, goal)
        assert not handle.accepted
        assert reason in fleet.rejection_reason(goal)
    handle = fleet.send(fleet.undock, Undock.Goal(coupled_name='robot7_robot8'))
    assert not handle.accepted


def test_lateral_dock_from_a_first_stage_error(fleet):
    response, feedback = run_dock(fleet, 'robot1', 'robot2', DockMode.LATERAL)
    r = response.result
    assert response.status == GoalStatus.STATUS_SUCCEEDED, r.error_msg
    assert r.error_code == Dock.Result.NONE and r.coupled_name == 'robot1_robot2'
    assert r.retries == 0
    # The fine stage started far off: the approach left centimetres and degrees of error.
    misalignment = max(abs(f.longitudinal_error_m) for f in feedback)
    heading = max(abs(f.heading_error_rad) for f in feedback)
    assert misalignment > 0.04 and heading > 5 * DEG, (misalignment, heading)
    states = {f.state for f in feedback}
    assert {Dock.Feedback.STATE_STAGING, Dock.Feedback.STATE_ALIGNING,
            Dock.Feedback.STATE_INTERLOCKING} <= states
    # Ground truth at latch: lateral within the goal (2 mm); heading within the latch's 1 deg (the
    # 0.5 deg goal holds offline, bench/RESULTS.md; over DDS at load 25-40 a late tick cost up to 0.7).
    e = true_errors(fleet, 'robot1', 'robot2', DockMode.LATERAL)
    assert abs(e.misalignment_m) <= 0.002 and abs(e.heading_rad) <= 1.0 * DEG, e
    assert abs(e.gap_m) <= 0.005, e           # contact found within a bridge step (load-dependent)
    assert abs(r.longitudinal_error_m) <= 0.003 and abs(r.heading_error_rad) <= 1.0 * DEG
    # The bridge's latch state follows the result on its own topic (late on a loaded machine).
    fleet.spin_while_not(lambda: 'robot2' in fleet.latch and fleet.latch['robot2'].engaged, 10.0,
                         'robot2 latch_state engaged')
    assert fleet.latch['robot2'].peer == 'robot1'


def test_the_latched_pair_has_its_frame_on_tf(fleet):
    """While latched, robot1_robot2/base_link hangs from robot1/base_link at the pair's reference
    point (midway between the centres: robot2 is on robot1's +y side, 0.30 m off), stamped like
    robot1's odometry."""
    # Subscribed here only: /tf is a heavy stream for the other tests' client.
    subscription = fleet.node.create_subscription(TFMessage, '/tf', fleet._on_tf, 100)

    def stamped_like_odometry() -> bool:
        # Within 10 us (the stamp goes through a float of seconds: about 0.2 us at today's epoch).
        stamps = sorted(fleet.base_stamps)
        return any(stamps and min(abs(s - b) for b in stamps[-100:]) < 10_000
                   for _, s, _ in fleet.pair_frames[-20:])
    try:
        fleet.spin_while_not(lambda: len(fleet.pair_frames) >= 5 and stamped_like_odometry(), 15,
                             lambda: f'the pair\'s frame on /tf, stamped like robot1\'s odometry '
                                     f'({len(fleet.pair_frames)} pair frames)')
    finally:
        fleet.node.destroy_subscription(subscription)
    _, _, t = fleet.pair_frames[-1]
    assert (t.header.frame_id, t.child_frame_id) == ('robot1/base_link', 'robot1_robot2/base_link')
    tr, q = t.transform.translation, t.transform.rotation
    assert abs(tr.x) < 0.01 and abs(tr.y - 0.15) < 0.01 and abs(2 * math.atan2(q.z, q.w)) < 0.02


# The injected miss is a bump outside the capture envelope: a collision, of kind docking.
@pytest.mark.expected_collisions(r'robot4 bumped robot3 while docking')
def test_longitudinal_dock_misses_once_then_succeeds(fleet):
    response, feedback = run_dock(fleet, 'robot3', 'robot4', DockMode.LONGITUDINAL)
    r = response.result
    assert response.status == GoalStatus.STATUS_SUCCEEDED, r.error_msg
    assert r.coupled_name == 'robot3_robot4'
    assert r.retries == 1                                 # the injected miss, then success
    assert any(f.retry == 1 and f.state == Dock.Feedback.STATE_STAGING for f in feedback)
    assert fleet.latch['robot4'].bumps >= 1
    assert 'lateral error' in fleet.latch['robot4'].last_bump_reason
    assert max(abs(f.lateral_error_m) for f in feedback) > 0.04
    e = true_errors(fleet, 'robot3', 'robot4', DockMode.LONGITUDINAL)
    assert abs(e.misalignment_m) <= 0.002 and abs(e.heading_rad) <= 1.0 * DEG, e


def test_coupled_pair_drives_the_square_as_one_body(fleet):
    pair = fleet.action_client(NavigateWaypoints, '/robot1_robot2/navigate_waypoints',
                               watch_rejections=False)
    # The member carrying the engaged latch takes no goals of its own.
    alone = NavigateWaypoints.Goal(waypoints=[Waypoint(x=0.5, y=1.3, theta=0.0)])
    assert not fleet.send(fleet.nav['robot2'], alone).accepted
    start_rel = fleet.truth['robot2'].relative_to(fleet.truth['robot1'])
    x0, y0 = 0.5, 0.65                    # the pair's reference point, midway between the centres
    square = [(x0, y0 + 1.0), (x0 + 1.0, y0 + 1.0), (x0 + 1.0, y0), (x0, y0)]
    goal = NavigateWaypoints.Goal()
    goal.waypoints = [Waypoint(x=x, y=y, theta=0.0) for x, y in square]
    goal.max_speed_mps = 0.1
    for r in ROBOTS:
        fleet.truth_by_stamp[r].clear()
    t0 = time.monotonic()
    handle = fleet.send(pair, goal)
    assert handle.accepted
    fleet.feedback.clear()
    response = fleet.result(handle, 120)
    r = response.result
    trace = [(round(f.current_pose.x, 3), round(f.current_pose.y, 3), round(f.current_pose.theta, 3),
              f.current_waypoint_index, round(f.cross_track_error_m, 3)) for f in fleet.feedback[::20]]
    assert response.status == GoalStatus.STATUS_SUCCEEDED, (r.error_msg, trace)
    assert math.hypot(r.final_pose.x - x0, r.final_pose.y - y0) < 0.011
    # Offline the pair keeps within 1 mm of the path (bench/RESULTS.md, docking); over DDS on the
    # shared 2-core test machine the coordinator's ticks stall (up to ~0.2 s at load 40) and the
    # corners overshoot by several cm, so the bound here is loose (measured: 27-130 mm at 0.15 m/s).
    assert 0 < r.max_deviation_m < 0.08 and 30.0 < r.duration_s < 100.0, (r.max_deviation_m, trace)
    # Both members moved, rigidly: their true relative pose did not change.
    log1 = [p for t, p in fleet.truth_log['robot1'] if t >= t0]
    far = max(math.hypot(p.x - x0, p.y - (y0 - 0.15)) for p in log1)
    assert far > 1.3
    # Same-step samples (one bridge step stamps both members alike).
    common = sorted(set(fleet.truth_by_stamp['robot1']) & set(fleet.truth_by_stamp['robot2']))
    assert len(common) > 50
    for stamp in common:
        rel = fleet.truth_by_stamp['robot2'][stamp].relative_to(fleet.truth_by_stamp['robot1'][stamp])
        assert math.hypot(rel.x - start_rel.x, rel.y - start_rel.y) < 0.002
    # The members' commands agree with the rigid constraint (the bridge's fight figure).
    assert fleet.latch['robot2'].fight_rad_s < 0.2
    # Ground truth: the pair's reference point came back near its start (odometry drift).
    mid = Pose2D(0.5 * (fleet.truth['robot1'].x + fleet.truth['robot2'].x),
                 0.5 * (fleet.truth['robot1'].y + fleet.truth['robot2'].y))
    assert math.hypot(mid.x - x0, mid.y - y0) < 0.08


def test_undock_and_both_robots_move_alone_again(fleet):
    for name, a, b in (('robot1_robot2', 'robot1', 'robot2'), ('robot3_robot4', 'robot3', 'robot4')):
        before = fleet.truth[b].relative_to(fleet.truth[a])
        handle = fleet.send(fleet.undock, Undock.Goal(coupled_name=name, separation_m=0.15))
        assert handle.accepted
        response = fleet.result(handle, 60)
        assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
        fleet.spin_for(1.0)
        assert not fleet.latch[b].engaged
        after = fleet.truth[b].relative_to(fleet.truth[a])
        gap = math.hypot(after.x, after.y) - math.hypot(before.x, before.y)
        assert 0.12 < gap < 0.18, gap
        # Each member's odometry (its pose: odometry localization) is where it truly stands: at the
        # release the coordinator re-seeded it where the pair's pose put it. Without that, robot2
        # and robot4 kept the odometry errors they started with (ODOM_ERRORS, 5-11 cm), and every
        # member the drift of its own wheels while latched. The robots stand (spin_for above).
        for r in (a, b):
            odom, truth = fleet.odom[r], fleet.truth[r]
            error = odom.distance_to(truth)
            yaw = abs(math.remainder(odom.theta - truth.theta, 2 * math.pi))
            print(f'{name}: {r}\'s odometry after the undock is {error * 1000:.1f} mm, '
                  f'{math.degrees(yaw):.2f} deg from the truth')
            assert error < 0.02 and yaw < 1.0 * DEG, (r, error, math.degrees(yaw))
    # The pair's server is gone; each robot takes goals of its own again.
    fleet.spin_for(1.0)                         # fresh odometry after the separation moves
    starts = {r: fleet.truth[r] for r in ('robot1', 'robot2')}
    handles = {}
    for r, (dx, dy) in (('robot1', (0.0, -0.2)), ('robot2', (0.25, 0.0))):
        p = fleet.odom[r]                       # goals are in each robot's own odom frame
        goal = NavigateWaypoints.Goal()
        goal.waypoints = [Waypoint(x=p.x + dx, y=p.y + dy, theta=p.theta)]
        handles[r] = fleet.send(fleet.nav[r], goal)
        assert handles[r].accepted
    for r, (dx, dy) in (('robot1', (0.0, -0.2)), ('robot2', (0.25, 0.0))):
        response = fleet.result(handles[r], 60)
        assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_msg
    fleet.spin_for(0.5)
    moved1 = fleet.truth['robot1'].distance_to(starts['robot1'])
    moved2 = fleet.truth['robot2'].distance_to(starts['robot2'])
    assert 0.17 < moved1 < 0.23 and 0.22 < moved2 < 0.28, (moved1, moved2)
