"""One commander per robot, checked from outside: every publisher of each robot's cmd_vel, told apart
by its DDS publisher gid (rclpy's MessageInfo of each message), and ordered by the publisher's own
source timestamps (one host clock), so that the order seen is the order written.

A publisher *holds* a robot from its first non-zero cmd_vel until it publishes a zero one (every
commander here stops the robot when it hands over) or falls silent for ``HOLD_S`` (1 s: the bridges'
command watchdog is shorter). A non-zero cmd_vel from a second publisher while another holds the
robot is a conflict: two commanders drive one robot in the same second. :meth:`CommanderWatch.check`
fails on any, naming the nodes.

    watch = CommanderWatch(node, ['robot1', 'robot2'])   # on a test's rclpy node, before it moves
    ...                                                  # spin that node as usual
    watch.check()                                        # AssertionError on two commanders at once
"""
from __future__ import annotations

from dataclasses import dataclass

from geometry_msgs.msg import Twist

from omnifleet_ros import qos

HOLD_S = 1.0


def publisher_gid(info) -> bytes:
    """The DDS gid of the publisher of a message, from the MessageInfo rclpy gives a callback that
    takes two arguments (message, info): what tells two publishers of one topic apart."""
    gid = info.get('publisher_gid')
    if gid is None:
        raise RuntimeError('this rclpy gives no publisher_gid in MessageInfo: cannot tell '
                           'publishers apart')
    data = gid['data'] if isinstance(gid, dict) else gid
    return bytes(data)


@dataclass
class _Event:
    stamp_ns: int       # the publisher's source timestamp
    gid: bytes
    moving: bool


class CommanderWatch:
    def __init__(self, node, robots: list[str], hold_s: float = HOLD_S):
        self.node = node
        self.hold_s = hold_s
        self.events: dict[str, list[_Event]] = {r: [] for r in robots}
        self.names: dict[bytes, str] = {}           # publisher gid -> node name
        self._asked: set[bytes] = set()
        for r in robots:
            qos.subscription(node, Twist, f'/{r}/cmd_vel', 'cmd_vel', 'watch',
                             lambda msg, info, r=r: self._on_cmd(r, msg, info))

    def _on_cmd(self, robot: str, msg: Twist, info) -> None:
        gid = publisher_gid(info)
        moving = any(abs(v) > 1e-9 for v in (msg.linear.x, msg.linear.y, msg.angular.z))
        self.events[robot].append(_Event(int(info['source_timestamp']), gid, moving))
        if gid not in self._asked:          # a new publisher: look its node up once
            self._asked.add(gid)
            self._learn_names(robot)

    def _learn_names(self, robot: str) -> None:
        for info in self.node.get_publishers_info_by_topic(f'/{robot}/cmd_vel'):
            gid = bytes(info.endpoint_gid)
            self.names.setdefault(gid, f'{info.node_namespace.rstrip("/")}/{info.node_name}')

    def name(self, gid: bytes) -> str:
        for known, name in self.names.items():     # endpoint gids may be longer (zero padded)
            if known[:len(gid)] == gid or gid[:len(known)] == known:
                return name
        return gid.hex()[:12]

    def movers(self, robot: str) -> list[str]:
        """Every publisher that sent ``robot`` a non-zero cmd_vel so far (node names)."""
        return sorted({self.name(e.gid) for e in self.events[robot] if e.moving})

    def conflicts(self) -> list[str]:
        out = []
        for robot, events in self.events.items():
            held: dict[bytes, int] = {}               # gid -> its last non-zero stamp
            for e in sorted(events, key=lambda e: e.stamp_ns):
                if not e.moving:
                    held.pop(e.gid, None)
                    continue
                for other, last in held.items():
                    if other != e.gid and e.stamp_ns - last <= self.hold_s * 1e9:
                        out.append(f'{robot}: {self.name(e.gid)} sent a non-zero cmd_vel '
                                   f'{(e.stamp_ns - last) / 1e9:.2f} s after {self.name(other)} did, '
                                   f'with no stop between')
                held[e.gid] = e.stamp_ns
        return out

    def check(self) -> None:
        found = self.conflicts()
        if found:
            shown = found[:10] + ([f'... {len(found) - 10} more'] if len(found) > 10 else [])
            raise AssertionError('two commanders drove one robot at once:\n' + '\n'.join(shown))
