"""What the fleet moves: agents. An agent is one robot, or (later) a coupled pair moving as one body.

Each agent has its own navigate_waypoints action server and pose topic and a round footprint; the
fleet plans and supervises agents, never robots directly, so a docked pair (a larger footprint, its
own server name, made of two member robots) is just another agent.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.validation import MAX_NAME_LENGTH, shown

_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


def check_name(name: str, what: str = 'robot name') -> str:
    """``name`` if it is a valid ROS name component (letters, digits, _; starts with a letter)."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f'{what} {shown(name)}: use letters, digits and _ only, starting with a letter')
    if len(name) > MAX_NAME_LENGTH:
        raise ValueError(f'{what} {shown(name)}: {len(name)} characters is longer than the limit of '
                         f'{MAX_NAME_LENGTH}')
    return name


@dataclass(frozen=True)
class AgentSpec:
    """One agent of the fleet.

    Attributes:
        name: the agent's name (a robot's namespace, e.g. ``robot1``, or a coupled pair's name).
        action_name: its NavigateWaypoints server, e.g. ``/robot1/navigate_waypoints``.
        pose_topic: its nav_msgs/Odometry pose topic (map-aligned frame), e.g. ``/robot1/odom``.
        footprint_radius_m: radius of its round footprint [m].
        members: for a coupled pair, the robots it is made of (empty for a single robot).
    """

    name: str
    action_name: str
    pose_topic: str
    footprint_radius_m: float = DEFAULT_ROBOT.footprint_radius_m
    members: tuple[str, ...] = ()

    @classmethod
    def robot(cls, name: str, pose_topic: str = 'odom',
              footprint_radius_m: float = DEFAULT_ROBOT.footprint_radius_m) -> 'AgentSpec':
        """A single robot in namespace ``/<name>`` with its server and pose topic in it."""
        check_name(name)
        return cls(name, f'/{name}/navigate_waypoints', f'/{name}/{pose_topic.lstrip("/")}',
                   footprint_radius_m)
