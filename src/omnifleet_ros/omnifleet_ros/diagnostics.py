"""diagnostic_msgs/DiagnosticArray on /diagnostics: one way for every node to say how it is.

Every node that can fail builds its statuses with :func:`status` and publishes them through
:class:`Diagnostics`: at 1 Hz from one timer, and at once when a node calls ``publish()`` on an
event (a robot's pose going stale), so a fault is seen well within 2 s.

The convention (what the dashboard and the tests rely on): a status about one robot has the robot's
name as ``hardware_id`` and a name ``<robot>/<node kind>: <what>`` ('robot1/navigate_server: goal');
a status about the node or the fleet has an empty hardware_id and a name ``<node kind>: <what>``.
The first value of every status is ``node``: the fully qualified name of the node that sent it.
Levels: OK, WARN (degraded, still working), ERROR (this robot or function does not work now).
"""
from __future__ import annotations

import time
from typing import Callable, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from omnifleet_ros import qos

TOPIC = '/diagnostics'
OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)
LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


def level_value(level) -> int:
    """A DiagnosticStatus level (a byte in rclpy) as an int."""
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def status(node: Node, kind: str, what: str, level, message: str, robot: str = '',
           values: dict | None = None) -> DiagnosticStatus:
    """One status of ``node`` (``kind``: its kind, 'mock_bridge'), about ``robot`` if given."""
    s = DiagnosticStatus()
    s.level = level
    s.name = f'{robot}/{kind}: {what}' if robot else f'{kind}: {what}'
    s.hardware_id = robot
    s.message = message
    s.values = [KeyValue(key='node', value=node.get_fully_qualified_name())]
    s.values += [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    return s


class Diagnostics:
    """Publishes ``collect()`` (the node's statuses) on /diagnostics at ``period_s`` and on
    ``publish()``."""

    def __init__(self, node: Node, collect: Callable[[], Iterable[DiagnosticStatus]],
                 period_s: float = 1.0, callback_group=None):
        self.node = node
        self.collect = collect
        self.pub = qos.publisher(node, DiagnosticArray, TOPIC, 'diagnostics')
        self.period_s = period_s
        self._last = -float('inf')
        node.create_timer(period_s, self.maybe_publish, callback_group=callback_group)

    def maybe_publish(self) -> None:
        """Publish if a period has passed since the last time (for nodes whose timers run late
        under a flood of messages: called from their message path)."""
        if time.monotonic() - self._last >= 0.9 * self.period_s:      # 0.9: timer jitter
            self.publish()

    def publish(self) -> None:
        self._last = time.monotonic()
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = list(self.collect())
        self.pub.publish(msg)


# Worst first: a robot is shown at the rank of its worst status.
RANK = {'OK': 0, 'WARN': 1, 'STALE': 2, 'ERROR': 3}


def worst_by_robot(received, now_s: float, stale_after_s: float) -> dict[str, dict]:
    """Per robot (hardware_id; '' for the fleet's own statuses) the worst of its statuses:
    {'level': 'OK' | 'WARN' | 'STALE' | 'ERROR', 'name': ..., 'message': ...}. ``received``:
    (arrival time [s], DiagnosticStatus) pairs, the newest of each status name; one not refreshed
    for ``stale_after_s`` counts as STALE (its node may be dead), unless it said ERROR."""
    worst: dict[str, dict] = {}
    for arrived, s in received:
        level = LEVEL_NAMES.get(level_value(s.level), 'ERROR')
        if now_s - arrived > stale_after_s and level != 'ERROR':
            level = 'STALE'
        best = worst.get(s.hardware_id)
        if best is None or RANK[level] > RANK[best['level']]:
            worst[s.hardware_id] = {'level': level, 'name': s.name, 'message': s.message}
    return worst
