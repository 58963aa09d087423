"""Node parameters declared the same way everywhere: a description helper, and the fleet layout
(robots, map, cell size, pose topic, footprint) of the nodes that serve the whole fleet (the fleet
planner and the task dispatcher), so both read one fleet the same way."""
from __future__ import annotations

from dataclasses import dataclass

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.planning import Grid, load_map
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.validation import require_parameters

# Where the layout's numbers are correct: (low, high, unit[, low excluded]).
LAYOUT_RANGES = {'cell_size_m': (0.0, 10.0, 'm', True), 'footprint_radius_m': (0.0, 5.0, 'm')}


def describe(text: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=text)


def drive_arguments(drive: dict, prefix: str = '') -> list[str]:
    """``--ros-args`` parameters of a drive model (``omnifleet_core.tracking``'s
    ``drive_compensation_options`` or ``closed_loop_drive_options``): the navigate server takes them
    with ``prefix='drive_'``, the dock coordinator without."""
    return [a for key, value in drive.items() for a in ('-p', f'{prefix}{key}:={float(value)}')]


@dataclass(frozen=True)
class FleetLayout:
    names: list[str]          # the robots (their namespaces)
    grid: Grid                # the map, cells of grid.cell_size_m [m], map frame
    pose_topic: str           # nav_msgs/Odometry topic in each robot's namespace
    footprint_m: float        # robot footprint radius [m]


def declare_fleet_layout(node: Node) -> FleetLayout:
    """Declare and check ``robots``, ``map``, ``cell_size_m``, ``pose_topic`` and
    ``footprint_radius_m`` on ``node``; ValueError names the parameter that is wrong."""
    names = list(node.declare_parameter(
        'robots', Parameter.Type.STRING_ARRAY, describe('robot names (namespaces) of the fleet')
    ).value or [])
    map_path = node.declare_parameter(
        'map', '', describe('MovingAI .map or Nav2 .yaml map; empty = the default warehouse')).value
    cell = node.declare_parameter('cell_size_m', 0.5, describe('cell size of a .map [m]')).value
    pose_topic = node.declare_parameter(
        'pose_topic', 'odom', describe('nav_msgs/Odometry pose topic in each robot namespace')).value
    footprint = node.declare_parameter(
        'footprint_radius_m', DEFAULT_ROBOT.footprint_radius_m,
        describe('robot footprint radius [m]: the cells a robot fits in, its planning clearance')).value
    require_parameters({'cell_size_m': cell, 'footprint_radius_m': footprint}, LAYOUT_RANGES)
    if not names:
        raise ValueError("robots: empty; name the fleet's robots, e.g. -p robots:=[robot1, robot2]")
    return FleetLayout(names, load_map(map_path or DEFAULT_MAP, cell_size_m=cell), pose_topic,
                       footprint)
