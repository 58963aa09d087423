"""The ``robots`` and ``initial_poses`` parameters of the nodes that host many robots in one process
(mock_bridge, localization, navigate_server): declared, defaulted and checked in one place."""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from omnifleet_core.geometry import Pose2D


def declare_robots(node: Node, description: str) -> tuple[list[str], bool]:
    """The robot names of parameter ``robots`` (string[]) and whether it was empty, in which case the
    node hosts one robot named by its namespace ('robot' in the root namespace)."""
    robots = list(node.declare_parameter('robots', Parameter.Type.STRING_ARRAY,
                                         ParameterDescriptor(description=description)).value or [])
    if robots:
        return robots, False
    return [node.get_namespace().strip('/') or 'robot'], True


def declare_initial_poses(node: Node, robots: list[str], description: str) -> list[Pose2D]:
    """Parameter ``initial_poses`` (double[]: x [m], y [m], theta [rad] per robot, map frame) as one
    pose per robot; empty = every robot at the origin. Raises ValueError naming the parameter."""
    flat = list(node.declare_parameter('initial_poses', Parameter.Type.DOUBLE_ARRAY,
                                       ParameterDescriptor(description=description)).value or [])
    if not flat:
        flat = [0.0] * (3 * len(robots))
    if len(flat) != 3 * len(robots):
        raise ValueError(f'initial_poses: need 3 numbers (x, y, theta) per robot, '
                         f'{3 * len(robots)} for {len(robots)} robots; got {len(flat)}')
    return [Pose2D(*flat[3 * i:3 * i + 3]) for i in range(len(robots))]
