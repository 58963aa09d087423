"""sim_mcu: one simulated STM32 (omnifleet_core.sim.mcu) on a pseudo-terminal, as a node.

It stands in for the robot and its motor controller behind ``serial_bridge``: the bridge opens
``link`` (a symlink to the pty, like a /dev/serial/by-id path) and runs unchanged. The node adds what
the pure simulator cannot publish (relative to the robot's namespace):
  ground_truth  out  nav_msgs/Odometry   the plant's true pose, map frame (simulation only: for
                                         evaluation and tests, never for control), 20 Hz
  fiducials     out  omnifleet_interfaces/FiducialSighting  floor codes seen by the simulated camera
                                         (not the MCU's: on a robot a camera node publishes them),
                                         stamped at the camera frame, as mock_bridge does
  /sim/collisions out omnifleet_interfaces/Collision  the robot's contacts with the blocked cells
                                         and the edge of ``map`` (omnifleet_core/sim/contacts.py, as
                                         mock_bridge: logged, the robot stopped at first touch, motion
                                         into the rack not obeyed). One process simulates one robot:
                                         robots against each other are not seen on this path.
Parameters: link (path of the symlink to create), faults (e.g. "corrupt=0.01,drop=0.01,garbage=0.5",
see LinkFaults), noise_profile, seed, initial_pose (x, y, theta in the map frame), map (file; '' =
none), cell_size_m (of a .map file).
"""
from __future__ import annotations

import math

from nav_msgs.msg import Odometry
from omnifleet_interfaces.msg import FiducialSighting as FiducialSightingMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node

from omnifleet_core.geometry import Pose2D
from omnifleet_core.sim.mcu import LinkFaults, SimulatedMcu
from omnifleet_core.sim.contacts import CollisionMonitor
from omnifleet_core.sim.plant import Plant
from omnifleet_ros.collisions import CollisionReporter, declare_map
from omnifleet_ros.conversions import frame_prefix
from omnifleet_ros import qos
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.odometry_cdr import OdometryWriter


def _describe(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text)


class SimMcuNode(Node):
    def __init__(self):
        super().__init__('sim_mcu')
        link = self.declare_parameter('link', '', _describe('symlink to create for the pty')).value
        spec = self.declare_parameter('faults', '', _describe('link faults, e.g. corrupt=0.01')).value
        profile = self.declare_parameter('noise_profile', 'realistic',
                                         _describe('plant noise profile')).value
        seed = self.declare_parameter('seed', 0, _describe('simulator random seed')).value
        pose = list(self.declare_parameter('initial_pose', [0.0, 0.0, 0.0],
                                           _describe('x [m], y [m], theta [rad], map frame')).value)
        if not link:
            raise ValueError('link: give the path of the symlink to create, e.g. /tmp/robot1.tty')
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f'initial_pose: need 3 finite numbers (x, y, theta), got {pose}')
        faults = LinkFaults.parse(spec)
        grid = declare_map(self)
        self.plant = Plant(Pose2D(*pose), profile, seed=seed)
        contacts = CollisionMonitor(self.plant.fleet, grid) if grid is not None else None
        self.mcu = SimulatedMcu(self.plant, faults, seed=seed, link_path=link, record_events=False,
                                contacts=contacts)
        self.frame = frame_prefix(self.get_namespace())
        self.collisions = CollisionReporter(self, [self.get_namespace().strip('/') or 'robot'])
        self.truth_pub = qos.publisher(self, Odometry, 'ground_truth', 'ground_truth')
        self.truth_writer = OdometryWriter('map', f'{self.frame}base_link')
        self.fiducial_pub = qos.publisher(self, FiducialSightingMsg, 'fiducials', 'fiducials')
        self.mcu.collect_fiducials = True
        self.create_timer(0.05, self._publish_truth)
        self.mcu.start()
        self.get_logger().info(f'simulated MCU on {link} -> {self.mcu.pty_name} '
                               f'(noise {profile!r}, seed {seed}, faults {spec or "none"})')

    def _publish_truth(self) -> None:
        with self.mcu.lock:
            pose = self.plant.true_pose()
        stamp = self.get_clock().now().to_msg()
        self.truth_pub.publish(self.truth_writer.serialize(
            stamp.sec, stamp.nanosec, float(pose.x), float(pose.y), float(pose.theta),
            0.0, 0.0, 0.0, 0.0, 0.0))
        sightings, plant_now = self.mcu.take_fiducials()
        now = self.get_clock().now()
        for c in self.mcu.take_collisions():
            self.collisions.report(c, (now - Duration(nanoseconds=int(max(0.0, plant_now - c.t_s)
                                                                      * 1e9))).to_msg())
        for m in sightings:
            stamp = (now - Duration(nanoseconds=int(max(0.0, plant_now - m.t_s) * 1e9))).to_msg()
            self.fiducial_pub.publish(FiducialSightingMsg(stamp=stamp, col=m.col, row=m.row, x_m=m.x_m,
                                                          y_m=m.y_m, theta_rad=m.theta_rad))

    def shutdown_hook(self) -> None:
        self.mcu.stop()


def main(argv=None) -> int:
    return run_node(SimMcuNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
