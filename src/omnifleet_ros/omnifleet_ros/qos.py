"""QoS shared by omnifleet's nodes (docs/qos.md).

Action services: rclpy's default service QoS keeps the last 10 requests (and responses), so a burst of
more than 10 goals in flight to one server, or from one client, loses requests or responses in the DDS
history, and their clients wait for an answer that never comes. Every omnifleet action server and
client keeps 1000 instead: a burst of hundreds of goals (a warehouse's orders arriving at once, a
fuzzer) is answered goal by goal. Goal rejections (``<action>/rejections``, one GoalRejection per
rejected goal, since a ROS 2 goal response carries no reason) are published and taken with the same
depth, so that each rejected goal of such a burst keeps its reason.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

ACTION_SERVICE_DEPTH = 1000
EVENT_DEPTH = 1000       # rejections: one per rejected goal

_SERVICE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=ACTION_SERVICE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: Keyword arguments of rclpy.action.ActionServer and ActionClient for every omnifleet action (the
#: three services' QoS; both ends name them alike).
ACTION_QOS = dict(goal_service_qos_profile=_SERVICE, result_service_qos_profile=_SERVICE,
                  cancel_service_qos_profile=_SERVICE)
