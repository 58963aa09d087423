"""The simulators' collisions as ROS: the ``map`` parameter, the /sim/collisions events and the log line.

Used by mock_bridge (the simulated world: every robot it hosts, driven in-process or by a simulated
MCU; map and robot-robot contacts). Geometry and response: omnifleet_core/sim/contacts.py.
"""
from __future__ import annotations

from omnifleet_interfaces.msg import Collision as CollisionMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from omnifleet_core.planning.grid import Grid, load_map
from omnifleet_core.sim.contacts import Collision
from omnifleet_ros import qos

TOPIC = '/sim/collisions'
# Transient local: a subscriber that joins late (the recorder, a test) still gets the last 100.
QOS = qos.profile('collisions', 'judge')


def declare_map(node: Node) -> Grid | None:
    """Parameters ``map`` (a MovingAI .map or Nav2 .yaml file, the fleet planner's; '' = none: only
    robot-robot contacts) and ``cell_size_m`` (of a .map file); the loaded grid or None."""
    path = node.declare_parameter('map', '', ParameterDescriptor(
        description='map whose blocked cells and edge the robots collide with (the fleet planner\'s '
                    'map file); empty = robot-robot contacts only')).value
    cell = node.declare_parameter('cell_size_m', 0.5, ParameterDescriptor(
        description='cell size of a MovingAI .map file [m]')).value
    if not path:
        return None
    return load_map(path, cell_size_m=float(cell))


class CollisionReporter:
    """Publishes each collision on /sim/collisions and logs its line (a warning)."""

    def __init__(self, node: Node, names: list[str]):
        self.node = node
        self.names = list(names)
        self.publisher = qos.publisher(node, CollisionMsg, TOPIC, 'collisions')
        self.count = 0

    def report(self, collision: Collision, stamp) -> CollisionMsg:
        text = collision.describe(self.names)
        msg = CollisionMsg()
        msg.stamp = stamp
        msg.kind = int(collision.kind.value)
        msg.robot = self.names[collision.robot]
        msg.other = self.names[collision.other] if collision.other is not None else ''
        msg.col, msg.row = collision.cell if collision.cell is not None else (-1, -1)
        msg.x_m, msg.y_m = (float(v) for v in collision.point)
        msg.relative_speed_mps = float(collision.closing_speed_mps)
        msg.depth_m = float(collision.depth_m)
        msg.description = text
        self.publisher.publish(msg)
        self.count += 1
        self.node.get_logger().warning(text)
        return msg
