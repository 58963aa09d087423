"""The QoS of every omnifleet topic, in one table (docs/qos.md says why each is what it is).

Every node takes its publishers' and subscriptions' QoS from :data:`TOPICS` through
:func:`publisher`, :func:`subscription` or :func:`profile`: a topic has one writer profile and one
profile per kind of reader (the localization integrates every wheel sample, the dock coordinator wants
only the newest). :func:`publisher` and :func:`subscription` check that the topic's name is the
table's, so the table and the code cannot drift apart (test/test_qos_table.py checks every topic a
launch creates against it).

The streams (cmd_vel, odom, the followed pose, wheel states, imu, ground truth) can be overridden by
parameter, rclpy's standard mechanism (``QoSOverridingOptions.with_default_policies()``, as Nav2 users
expect): ``qos_overrides./robot1/odom.publisher.reliability: best_effort``, ``...depth``, ``...history``
(``subscription`` for a reader), given to the node like any parameter (``--ros-args -p``, a parameter
file). The overrides are read once, when the publisher or subscription is made.

Action services: rclpy's default service QoS keeps the last 10 requests (and responses), so a burst of
more than 10 goals in flight to one server, or from one client, loses requests or responses in the DDS
history, and their clients wait for an answer that never comes. Every omnifleet action server and
client keeps 1000 instead: a burst of hundreds of goals (a warehouse's orders arriving at once, a
fuzzer) is answered goal by goal. Goal rejections (``<action>/rejections``, one GoalRejection per
rejected goal, since a ROS 2 goal response carries no reason) are published and taken with the same
depth, so that each rejected goal of such a burst keeps its reason.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions

ACTION_SERVICE_DEPTH = 1000
EVENT_DEPTH = 1000       # rejections: one per rejected goal

_SERVICE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=ACTION_SERVICE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: Keyword arguments of rclpy.action.ActionServer and ActionClient for every omnifleet action (the
#: three services' QoS; both ends name them alike).
ACTION_QOS = dict(goal_service_qos_profile=_SERVICE, result_service_qos_profile=_SERVICE,
                  cancel_service_qos_profile=_SERVICE)

RELIABLE, BEST_EFFORT = 'reliable', 'best_effort'
VOLATILE, TRANSIENT_LOCAL = 'volatile', 'transient_local'
#: The offered deadline of the 50 Hz streams [s]: the staleness limits of their consumers (the
#: bridge's cmd_timeout_s, the navigate server's pose_timeout_s, both 0.5 s).
STREAM_DEADLINE_S = 0.5


@dataclass(frozen=True)
class Qos:
    """One end's QoS: KEEP_LAST ``depth``; ``deadline_s`` offered (a writer) or requested (a reader),
    ``math.inf`` for none; liveliness AUTOMATIC with an infinite lease (docs/qos.md: why)."""
    reliability: str = RELIABLE
    durability: str = VOLATILE
    depth: int = 10
    deadline_s: float = math.inf

    def __post_init__(self):
        if self.reliability not in (RELIABLE, BEST_EFFORT):
            raise ValueError(f'reliability: {self.reliability!r} is neither {RELIABLE} nor {BEST_EFFORT}')
        if self.durability not in (VOLATILE, TRANSIENT_LOCAL):
            raise ValueError(f'durability: {self.durability!r} is neither {VOLATILE} nor {TRANSIENT_LOCAL}')
        if not (isinstance(self.depth, int) and self.depth >= 1):
            raise ValueError(f'depth: must be an integer >= 1, got {self.depth!r}')
        if not self.deadline_s > 0:
            raise ValueError(f'deadline_s: must be > 0 (math.inf for none), got {self.deadline_s!r}')

    def profile(self) -> QoSProfile:
        q = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                       reliability=ReliabilityPolicy.RELIABLE if self.reliability == RELIABLE
                       else ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE if self.durability == VOLATILE
                       else DurabilityPolicy.TRANSIENT_LOCAL,
                       liveliness=LivelinessPolicy.AUTOMATIC)
        if math.isfinite(self.deadline_s):
            q.deadline = Duration(nanoseconds=int(round(self.deadline_s * 1e9)))
        return q

    def text(self) -> str:
        deadline = 'none' if math.isinf(self.deadline_s) else f'{self.deadline_s:g} s'
        return f'{self.reliability}, {self.durability}, depth {self.depth}, deadline {deadline}'


@dataclass(frozen=True)
class Topic:
    """A topic: its name (``{robot}`` stands for a robot's or a pair's name; a node in a robot's
    namespace may name it relatively, ``cmd_vel``), the writer's QoS, each reader's, whether its
    QoS can be overridden by parameter, and why it is what it is."""
    name: str
    writer: Qos
    readers: dict[str, Qos] = field(default_factory=dict)
    overridable: bool = False
    why: str = ''

    def pattern(self) -> re.Pattern:
        return re.compile('^' + re.sub(r'\\\{[a-z]+\\\}', '[A-Za-z0-9_]+', re.escape(self.name)) + '$')

    def matches(self, topic: str) -> bool:
        """Whether ``topic`` is this topic (absolute, or relative to a robot's namespace)."""
        if topic.startswith('/'):
            return bool(self.pattern().match(topic))
        # Relative: in a robot's namespace, or in the root namespace.
        return bool(self.pattern().match('/robot/' + topic) or self.pattern().match('/' + topic))


_STREAM = Qos(RELIABLE, VOLATILE, 10, STREAM_DEADLINE_S)   # a 50 Hz stream as published
_LATCHED = Qos(RELIABLE, TRANSIENT_LOCAL, 1)                # state a late joiner needs at once
_EVENT = Qos(RELIABLE, VOLATILE, EVENT_DEPTH)               # one message per event, each one kept
_NEWEST = Qos(RELIABLE, VOLATILE, 1)                        # a reader that wants the newest only
_EVERY = Qos(RELIABLE, VOLATILE, 200)                       # a reader that integrates every sample

#: Every topic an omnifleet node publishes or subscribes to, by key.
TOPICS: dict[str, Topic] = {
    'cmd_vel': Topic(
        '/{robot}/cmd_vel', Qos(RELIABLE, VOLATILE, 10),
        {'bridge': Qos(RELIABLE, VOLATILE, 10), 'watch': Qos(RELIABLE, VOLATILE, 100)},
        overridable=True,
        why='Each twist replaces the last; the bridge stops the wheels on one older than '
            'cmd_timeout_s (0.5 s), so a lost twist is bounded in time by the bridge, not by QoS. '
            'Reliable both ends: under loss5 and delay50 the split deployment\'s moves succeed '
            '(test_split_launch), and a best-effort reader of Fast DDS once stayed deaf after a '
            'dropout (eProsima/Fast-DDS#514); the stall of ros2/ros2#540 is bounded by the same '
            'staleness limit. No deadline offered: the navigate server publishes only while it '
            'drives. The watch (commander_watch) counts every twist: a deeper queue.'),
    'odom': Topic(
        '/{robot}/odom', _STREAM,
        {'localization': Qos(RELIABLE, VOLATILE, 50), 'follower': _NEWEST,
         'history': Qos(RELIABLE, VOLATILE, 10), 'dock': _NEWEST, 'ready': _NEWEST,
         'view': Qos(RELIABLE, VOLATILE, 5)},
        overridable=True,
        why='The bridge\'s wheel odometry at 50 Hz (also the followed pose with --localization '
            'odom). Reliable as published so that every reader matches (a bag, a tool); readers '
            'keep shallow queues (Nav2\'s guidance, ros-navigation/navigation2#4888), the '
            'navigate server (which steers by the newest at each 20 Hz tick), the dock coordinator '
            'and readiness only the newest; under a fused pose the navigate server keeps the '
            'odometry since it (history). Deadline 0.5 s offered, the followers\' '
            'staleness limit; readers request none (the staleness is judged from receive times). '
            'The fleet planner and the task dispatcher follow its fleet copy (odom_fleet).'),
    'odom_fleet': Topic(
        '/{robot}/odom/fleet', _STREAM, {'fleet': _NEWEST, 'tasks': _NEWEST},
        overridable=True,
        why='The fleet copy of odom (omnifleet_ros.pose_stream): the same messages at 10 Hz of '
            'their stamps, for the readers that act at 10 Hz or less and take the newest when they '
            'read it (pose_inbox.PolledSubscription): 100 fewer deliveries a second per robot. '
            'The fleet names a robot unresponsive 1.2 s after its last one.'),
    'pose': Topic(
        '/{robot}/localization/pose', _STREAM,
        {'follower': _NEWEST, 'dock': _NEWEST, 'ready': _NEWEST,
         'view': Qos(RELIABLE, VOLATILE, 5)},
        overridable=True,
        why='The followed pose (the localization\'s fused estimate), 25 Hz (pose_rate_hz): like '
            'odom. The navigate server stops the robot on one older than pose_timeout_s (0.5 s). '
            'The fleet planner and the task dispatcher follow its fleet copy (pose_fleet).'),
    'pose_fleet': Topic(
        '/{robot}/localization/pose/fleet', _STREAM, {'fleet': _NEWEST, 'tasks': _NEWEST},
        overridable=True,
        why='The fleet copy of the fused pose (omnifleet_ros.pose_stream), 10 Hz: like odom_fleet.'),
    'wheel_states': Topic(
        '/{robot}/wheel_states', _STREAM,
        {'localization': _EVERY, 'peer': Qos(RELIABLE, VOLATILE, 10), 'dock': _NEWEST,
         'calibration': _EVERY},
        overridable=True,
        why='Encoder positions at 50 Hz: the localization takes every sample, so its queue holds '
            '4 s of them for a busy executor; the dock coordinator reads only the newest.'),
    'imu': Topic(
        '/{robot}/imu', Qos(RELIABLE, VOLATILE, 10),
        {'localization': _EVERY, 'calibration': _EVERY, 'dock': _EVERY},
        overridable=True,
        why='The z gyro (a mean rate per message): the localization and a latched pair\'s bridge '
            '(robot_a\'s, from its dock on) integrate each one, so they keep a deep queue; no '
            'deadline (the simulated gyro publishes at its own rate).'),
    'ground_truth': Topic(
        '/{robot}/ground_truth', _STREAM,
        {'contacts': Qos(RELIABLE, VOLATILE, 10), 'judge': Qos(RELIABLE, VOLATILE, 50),
         'ready': _NEWEST},
        overridable=True,
        why='The simulator\'s true pose (simulation only), what every test judges on: reliable '
            'so that the judge misses nothing it can get, a deeper queue for the judge.'),
    'fiducials': Topic(
        '/{robot}/fiducials', Qos(RELIABLE, VOLATILE, 10),
        {'localization': _EVERY, 'calibration': _EVERY},
        why='Marker sightings: rare and each one corrects the pose, so every one is kept.'),
    'set_odometry': Topic(
        '/{robot}/set_odometry', Qos(RELIABLE, VOLATILE, 10), {'bridge': Qos(RELIABLE, VOLATILE, 10)},
        why='A re-seed of the bridge\'s odometry (the dock coordinator\'s, once per member at an '
            'undock): an event, reliable so that it arrives; volatile, so that an old re-seed never '
            'moves the odometry of a bridge that (re)joins later.'),
    'latch_engaged': Topic(
        '/{robot}/latch_engaged', Qos(RELIABLE, VOLATILE, 10),
        {'follower': Qos(RELIABLE, VOLATILE, 10), 'dock': _NEWEST},
        why='The latch sensor: state, the newest is what counts.'),
    'latch_state': Topic(
        '/{robot}/latch_state', Qos(RELIABLE, VOLATILE, 10),
        {'view': Qos(RELIABLE, VOLATILE, 5)},
        why='The simulated latch\'s state (diagnostics; the dock coordinator reads the latch switch): '
            'the newest is what counts.'),
    'dock_sensor': Topic(
        '/{robot}/dock_sensor', Qos(RELIABLE, VOLATILE, 10),
        {'dock': Qos(RELIABLE, VOLATILE, 10)},
        why='Readings of the partner\'s beacon during fine alignment: the controller takes each.'),
    'plan': Topic(
        '/{robot}/plan', Qos(RELIABLE, VOLATILE, 1),
        {'view': Qos(RELIABLE, VOLATILE, 5)},
        why='The fleet\'s plan of a robot (nav_msgs/Path), replaced by each re-plan: the newest.'),
    'robot_description': Topic(
        '/{robot}/robot_description', _LATCHED, {},
        why='Static: latched, as robot_state_publisher does.'),
    'navigate_rejections': Topic(
        '/{robot}/navigate_waypoints/rejections', _EVENT, {'client': _EVENT},
        why='One GoalRejection per rejected goal (a goal response carries no reason): each kept.'),
    'navigate_feedback': Topic(
        '/{robot}/navigate_waypoints/_action/feedback', Qos(RELIABLE, VOLATILE, 10), {},
        why='rclpy\'s default action feedback: progress, replaced by the next; the fleet follows '
            'a robot by its pose, not by this feedback.'),
    'navigate_status': Topic(
        '/{robot}/navigate_waypoints/_action/status', _LATCHED, {'view': _LATCHED},
        why='rclpy\'s action status default: latched, the current goals\' states.'),
    'map': Topic(
        '/map', _LATCHED, {'view': _LATCHED},
        why='Static: latched (transient local, depth 1), so that a late joiner gets it at once '
            '(navigation2#4888: transient local for static data).'),
    'markers': Topic(
        '/fleet/markers', _LATCHED, {},
        why='The fleet\'s view for RViz/Foxglove: the newest, latched.'),
    'couplings': Topic(
        '/fleet/couplings', _LATCHED,
        {'fleet': _LATCHED, 'follower': _LATCHED, 'localization': _LATCHED},
        why='Which robots are latched together: state a restarted node needs at once, latched.'),
    'robot_modes': Topic(
        '/fleet/robot_modes', _LATCHED,
        {'follower': _LATCHED, 'dock': _LATCHED, 'view': _LATCHED, 'tasks': _LATCHED,
         'judge': _LATCHED},
        why='Who commands each robot: a late joiner (a restarted navigate server) must get the '
            'current modes at once, latched.'),
    'tasks': Topic(
        '/fleet/tasks', _LATCHED, {'view': _LATCHED},
        why='The task queue: state, latched.'),
    'fleet_rejections': Topic(
        '/fleet/{action}/rejections', _EVENT, {'client': _EVENT},
        why='FleetMove, Dock, Undock and task rejections: one per rejected goal, each kept.'),
    'task_feedback': Topic(
        '/fleet/task/_action/feedback', _EVENT, {},
        why='ExecuteTask feedback: each task\'s progress event kept (a burst of tasks accepted in '
            'one tick sends one feedback each).'),
    'fleet_feedback': Topic(
        '/fleet/{action}/_action/feedback', Qos(RELIABLE, VOLATILE, 10), {},
        why='rclpy\'s default action feedback (FleetMove: the robots\' states, unresponsive named).'),
    'fleet_status': Topic(
        '/fleet/{action}/_action/status', _LATCHED, {'view': _LATCHED},
        why='rclpy\'s action status default: latched.'),
    'collisions': Topic(
        '/sim/collisions', Qos(RELIABLE, TRANSIENT_LOCAL, 100), {'judge': Qos(RELIABLE, TRANSIENT_LOCAL, 100)},
        why='Each collision is an event that must reach a judge that joined late (a recorder, a '
            'test): transient local, the last 100.'),
    'diagnostics': Topic(
        '/diagnostics', Qos(RELIABLE, VOLATILE, 10), {'view': Qos(RELIABLE, VOLATILE, 50)},
        why='1 Hz status of every node: reliable, the aggregator (dashboard, launcher) keeps a '
            'second of every node\'s.'),
    'tf': Topic(
        '/tf', Qos(RELIABLE, VOLATILE, 100), {},
        why='As tf2_ros: reliable with a deep queue.'),
    'tf_static': Topic(
        '/tf_static', _LATCHED, {},
        why='As tf2_ros: latched.'),
    'clock': Topic(
        '/clock', Qos(RELIABLE, VOLATILE, 10), {},
        why='Replay\'s simulated time: each tick.'),
}

#: QoS of a topic not in the table: a recorder of any topic takes every sample it can (a deep
#: queue, transient local where the publisher latches), a player publishes it alike.
RECORD = Qos(RELIABLE, VOLATILE, 100)
RECORD_LATCHED = Qos(RELIABLE, TRANSIENT_LOCAL, 1)

#: The ROS 2 infrastructure topics every node has: not omnifleet's to choose.
INFRASTRUCTURE = ('/rosout', '/parameter_events')


def topic(key: str) -> Topic:
    try:
        return TOPICS[key]
    except KeyError:
        raise ValueError(f'unknown topic key {key!r}; known: {", ".join(TOPICS)}') from None


def profile(key: str, reader: str | None = None) -> QoSProfile:
    """The QoSProfile of topic ``key``'s writer, or of its reader ``reader``."""
    t = topic(key)
    if reader is None:
        return t.writer.profile()
    try:
        return t.readers[reader].profile()
    except KeyError:
        raise ValueError(f'topic {key!r} has no reader {reader!r}; its readers: '
                         f'{", ".join(t.readers) or "none"}') from None


def key_of(name: str) -> str | None:
    """The table key of an absolute topic name, or None when the table does not have it."""
    for key, t in TOPICS.items():
        if t.matches(name):
            return key
    return None


def pose_key(pose_topic: str) -> str:
    """The table key of a followed pose topic (parameter ``pose_topic``, relative to a robot's
    namespace: ``odom`` or ``localization/pose``)."""
    for key in ('odom', 'pose'):
        if TOPICS[key].matches(pose_topic):
            return key
    raise ValueError(f'pose_topic: {pose_topic!r} has no QoS in omnifleet_ros/qos.py; a followed pose '
                     f'is odom or localization/pose')


def fleet_key(key: str) -> str:
    """The table key of the fleet copy (omnifleet_ros.pose_stream) of pose topic ``key``."""
    try:
        return {'odom': 'odom_fleet', 'pose': 'pose_fleet'}[key]
    except KeyError:
        raise ValueError(f'topic {key!r} has no fleet copy (odom and pose have)') from None


def rejections_key(action: str) -> str:
    """The table key of action ``action``'s rejections topic."""
    key = key_of('/' + action.strip('/') + '/rejections')
    if key not in ('navigate_rejections', 'fleet_rejections'):
        raise ValueError(f'action {action!r}: its rejections topic has no QoS in '
                         f'omnifleet_ros/qos.py (an omnifleet action is /<robot>/navigate_waypoints '
                         f'or /fleet/<action>)')
    return key


def _checked(key: str, name: str) -> Topic:
    t = topic(key)
    if not t.matches(name):
        raise ValueError(f'topic {name!r} is not {key!r} ({t.name}) of the QoS table')
    return t


def _overriding(t: Topic) -> dict:
    return {'qos_overriding_options': QoSOverridingOptions.with_default_policies()} \
        if t.overridable else {}


def publisher(node, msg_type, name: str, key: str, **kwargs):
    """``node.create_publisher`` with topic ``key``'s writer QoS (overridable where the table says)."""
    t = _checked(key, name)
    return node.create_publisher(msg_type, name, t.writer.profile(), **_overriding(t), **kwargs)


def subscription(node, msg_type, name: str, key: str, reader: str, callback, **kwargs):
    """``node.create_subscription`` with topic ``key``'s QoS for reader ``reader``."""
    t = _checked(key, name)
    return node.create_subscription(msg_type, name, callback, profile(key, reader),
                                    **_overriding(t), **kwargs)


def polled_subscription(node, msg_type, name: str, key: str, reader: str):
    """A pose_inbox.PolledSubscription (raw, served by no executor) with topic ``key``'s QoS for
    reader ``reader``."""
    from omnifleet_ros.pose_inbox import PolledSubscription
    t = _checked(key, name)
    return PolledSubscription(node, msg_type, name, profile(key, reader), **_overriding(t))


def markdown_table() -> str:
    """The table as docs/qos.md shows it (``python3 -m omnifleet_ros.qos`` prints it)."""
    rows = ['| topic | writer | readers (depth) | by parameter | why |', '| --- | --- | --- | --- | --- |']
    for t in TOPICS.values():
        readers = ', '.join(f'{name} {q.depth}' + ''.join(
            f' {v}' for v, w in ((q.reliability, t.writer.reliability),
                                 (q.durability, t.writer.durability)) if v != w)
            + ('' if math.isinf(q.deadline_s) else f' deadline {q.deadline_s:g} s')
            for name, q in t.readers.items()) or '-'
        rows.append(f'| `{t.name}` | {t.writer.text()} | {readers} | '
                    f'{"yes" if t.overridable else "no"} | {t.why} |')
    return '\n'.join(rows)


if __name__ == '__main__':
    print(markdown_table())
