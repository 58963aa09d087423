"""The robots' modes over ROS: /fleet/robot_modes (omnifleet_interfaces/RobotModes, transient local)
built from and read into omnifleet_core.fleet.modes, and the /fleet/claim request, in one place."""
from __future__ import annotations

from omnifleet_interfaces.msg import RobotMode as RobotModeMsg, RobotModes

from omnifleet_core.fleet.modes import Mode, ModeBoard, RobotMode
from omnifleet_ros import qos

MODES_TOPIC = '/fleet/robot_modes'
CLAIM_SERVICE = '/fleet/claim'
# Transient local, depth 1: a late joiner (a restarted navigate server) gets the current modes
# (omnifleet_ros/qos.py, docs/qos.md).
MODES_QOS = qos.profile('robot_modes')


def modes_msg(board: ModeBoard, stamp) -> RobotModes:
    msg = RobotModes(stamp=stamp)
    for m in board.modes():
        msg.robots.append(RobotModeMsg(robot=m.robot, mode=m.mode.value, owner=m.owner,
                                       goal_id=m.goal_id, partner=m.partner, pair=m.pair,
                                       detail=m.detail))
    return msg


def modes_from_msg(msg: RobotModes) -> dict[str, RobotMode]:
    """robot -> its RobotMode; an entry of an unknown mode is left out."""
    out = {}
    for m in msg.robots:
        try:
            mode = Mode(m.mode)
        except ValueError:
            continue
        out[m.robot] = RobotMode(m.robot, mode, m.owner, m.goal_id, m.partner, m.pair, m.detail)
    return out


def goal_id_hex(goal_handle) -> str:
    """An action goal's id as 32 hex digits (the goal_id of the modes)."""
    return bytes(goal_handle.goal_id.uuid).hex()
