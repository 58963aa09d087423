"""The navigate server refuses a goal for a stale pose only when its control tick found the pose stale:
a pose that merely waited in the process's queue behind a burst of goals (the fleet_scaling load of 50
robots: 25 goals to one server at once on a busy machine) is not a dead bridge.

In-process (no DDS traffic needed): the server's goal callback and tick are called directly, with the
pose inbox fed and aged by hand, so the outcome does not depend on timing."""
from __future__ import annotations

import math
import time

import pytest
import rclpy
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import NavigateWaypoints
from omnifleet_interfaces.msg import Waypoint
from rclpy.action import GoalResponse
from rclpy.serialization import serialize_message

from omnifleet_core.geometry import Pose2D
from omnifleet_ros.navigate_server import NavigateServer
from omnifleet_ros.testing import unique_domain_id


@pytest.fixture
def server():
    rclpy.init(args=['--ros-args', '-r', '__ns:=/robot1'], domain_id=unique_domain_id())
    node = NavigateServer()
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown()


def _pose(robot, age_s: float = 0.0) -> None:
    """The pose at (0.25, 0.25), arrived ``age_s`` ago."""
    msg = Odometry()
    msg.pose.pose.position.x, msg.pose.pose.position.y = 0.25, 0.25
    msg.pose.pose.orientation.w = 1.0
    robot.inbox.on_raw(serialize_message(msg), time.monotonic() - age_s)


def test_a_pose_queued_behind_a_burst_of_goals_is_not_stale_but_a_dead_bridge_is(server):
    robot = server.robots[0]
    goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=0.25, y=0.25, theta=0.0)])
    assert server._on_goal(robot, goal) == GoalResponse.REJECT        # no pose ever
    _pose(robot)
    server._tick()
    assert not robot.pose_stale
    # The newest pose arrived 0.8 s ago (> pose_timeout_s 0.5 s) while the process was busy with
    # goals; the last tick saw a fresh one: accepted.
    _pose(robot, age_s=0.8)
    assert server._on_goal(robot, goal) == GoalResponse.ACCEPT
    # The tick now finds it stale (nothing came since): the bridge is gone, goals are refused.
    server._tick()
    assert robot.pose_stale
    assert server._on_goal(robot, goal) == GoalResponse.REJECT
    # A pose arrives: accepted at once, before the next tick.
    _pose(robot)
    assert server._on_goal(robot, goal) == GoalResponse.ACCEPT


class _Handle:
    """The part of a goal handle the control tick uses."""
    is_cancel_requested = False
    is_active = True

    def publish_feedback(self, feedback) -> None:
        pass

    def abort(self) -> None:
        self.is_active = False

    succeed = canceled = abort


def test_a_pose_older_than_the_hold_limit_holds_the_robot_and_the_goal_goes_on(server):
    from omnifleet_core.control import make_controller
    from omnifleet_ros.waypoint_run import WaypointRun
    robot = server.robots[0]
    sent = []
    robot.cmd_pub.publish = sent.append
    _pose(robot)
    goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=1.25, y=0.25, theta=0.0)], max_speed_mps=0.2)
    robot.run, _ = WaypointRun.start(_Handle(), make_controller('tracker', server.params), goal,
                                     robot.pose, [Pose2D(1.25, 0.25, 0.0)])
    for _ in range(5):                   # fresh poses: it drives
        _pose(robot)
        robot.run.last_tick -= 0.05
        server._tick()
    assert sent[-1].linear.x > 0.0
    # The pose is 0.3 s old (beyond pose_hold_s 0.2, within pose_timeout_s 0.5): held, not aborted.
    _pose(robot, age_s=0.3)
    server._tick()
    assert (sent[-1].linear.x, sent[-1].linear.y, sent[-1].angular.z) == (0.0, 0.0, 0.0)
    assert not robot.run.finished and robot.run.holds == 1
    _pose(robot)                         # poses return: it drives on
    robot.run.last_tick -= 0.05
    server._tick()
    assert sent[-1].linear.x > 0.0 and not robot.run.finished
    _pose(robot, age_s=0.6)              # beyond pose_timeout_s: stopped and aborted
    server._tick()
    assert robot.run.finished and sent[-1].linear.x == 0.0


def _odometry(x: float, y: float, stamp_s: float) -> bytes:
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp_s), int(round(stamp_s % 1 * 1e9))
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.w = 1.0
    return serialize_message(msg)


def test_a_late_fused_pose_is_brought_forward_by_the_odometry_since_its_stamp():
    rclpy.init(args=['--ros-args', '-r', '__ns:=/robot1', '-p', 'pose_topic:=localization/pose'],
               domain_id=unique_domain_id())
    node = NavigateServer()
    try:
        robot = node.robots[0]
        assert robot.odom is not None
        # Odometry (odom frame) at 50 Hz: the robot drives +x at 0.25 m/s from 10.00 s to 11.00 s.
        for k in range(51):
            t = 10.0 + k * 0.02
            robot.odom.on_raw(_odometry(1.0 + 0.25 * (t - 10.0), 2.0, t))
        # The fused pose (map frame, 0.4 m off the odom frame in y) of the odometry at 10.60 s
        # arrives only now, 0.4 s late: the robot has moved 0.10 m since.
        robot.inbox.on_raw(_odometry(0.40, 0.65, 10.60))
        pose = robot.pose
        assert pose.x == pytest.approx(0.50, abs=1e-9) and pose.y == pytest.approx(0.65, abs=1e-9)
        assert robot.pose_lag_s == pytest.approx(0.40, abs=1e-6)
        # One stamped before the odometry's history begins is followed as it is.
        robot.inbox.on_raw(_odometry(0.30, 0.65, 9.0))
        assert (robot.pose.x, robot.pose.y) == (0.30, 0.65)
        assert robot.pose_lag_s == math.inf
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_a_fused_pose_far_behind_the_odometry_holds_the_robot_then_aborts_the_goal():
    """A localization working through a backlog publishes poses on time that describe the robot
    1.1 s ago (seen at load 20: up to 2 s), beyond pose_lag_limit_s (1 s): the robot is held, and
    the goal aborted if it lasts."""
    from omnifleet_core.control import make_controller
    from omnifleet_ros.waypoint_run import WaypointRun
    rclpy.init(args=['--ros-args', '-r', '__ns:=/robot1', '-p', 'pose_topic:=localization/pose'],
               domain_id=unique_domain_id())
    node = NavigateServer()
    try:
        robot = node.robots[0]
        sent = []
        robot.cmd_pub.publish = sent.append
        for k in range(51):
            robot.odom.on_raw(_odometry(0.25 + 0.005 * k, 0.25, 10.0 + k * 0.02))
        robot.inbox.on_raw(_odometry(0.40, 0.25, 10.9))          # 0.1 s behind: steered by
        goal = NavigateWaypoints.Goal(waypoints=[Waypoint(x=1.75, y=0.25, theta=0.0)],
                                      max_speed_mps=0.2)
        robot.run, _ = WaypointRun.start(_Handle(), make_controller('tracker', node.params), goal,
                                         robot.pose, [Pose2D(1.75, 0.25, 0.0)])
        for _ in range(3):
            robot.inbox.on_raw(_odometry(0.40, 0.25, 10.9))
            robot.run.last_tick -= 0.05
            node._tick()
        assert sent[-1].linear.x > 0.0 and robot.run.holds == 0
        robot.inbox.on_raw(_odometry(0.40, 0.25, 9.9))           # 1.1 s behind: held
        node._tick()
        assert (sent[-1].linear.x, sent[-1].linear.y, sent[-1].angular.z) == (0.0, 0.0, 0.0)
        assert robot.run.holds == 1 and not robot.run.finished
        robot.behind_since -= 0.6                                  # for longer than 0.5 s: aborted
        robot.inbox.on_raw(_odometry(0.40, 0.25, 9.9))
        node._tick()
        assert robot.run.finished and sent[-1].linear.x == 0.0
    finally:
        node.destroy_node()
        rclpy.shutdown()
