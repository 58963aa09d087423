"""contact_watch: robot-robot contacts on ground truth when the robots are simulated apart.

The split launch (``omnifleet launch --role robot``) simulates each robot in its own mock_bridge, so
no simulator sees two robots. This node, on the fleet side (``--role fleet``), follows every robot's
``/<robot>/ground_truth`` and reports each contact that begins (omnifleet_core/sim/contact_watch.py)
as the simulators do: on /sim/collisions and as the warning line ``collision: robot1 and robot2
touched ...; not stopped (simulated apart)`` that the launcher counts. It cannot stop the robots (their plants are in other
processes): it is the check, not the physics.

Parameters: robots (string[], required).
"""
from __future__ import annotations

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.time import Time

from omnifleet_core.sim.contact_watch import ContactWatch
from omnifleet_ros.collisions import CollisionReporter
from omnifleet_ros import qos
from omnifleet_ros.node_runner import run_node


class ContactWatchNode(Node):
    def __init__(self):
        super().__init__('contact_watch')
        robots = list(self.declare_parameter('robots', [''], ParameterDescriptor(
            description='robots whose ground_truth is watched')).value)
        robots = [r for r in robots if r]
        if len(robots) < 1:
            raise ValueError('robots: name at least one robot')
        self.watch = ContactWatch(robots)
        self.reporter = CollisionReporter(self, robots)
        for name in robots:
            qos.subscription(self, Odometry, f'/{name}/ground_truth', 'ground_truth', 'contacts',
                             lambda msg, n=name: self._on_truth(n, msg))

    def _on_truth(self, name: str, msg: Odometry) -> None:
        t_s = Time.from_msg(msg.header.stamp).nanoseconds * 1e-9
        p = msg.pose.pose.position
        for collision in self.watch.update(name, t_s, p.x, p.y):
            self.reporter.report(collision, msg.header.stamp)


def main(argv=None) -> int:
    return run_node(ContactWatchNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
