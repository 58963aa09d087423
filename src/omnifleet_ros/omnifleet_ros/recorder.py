"""recorder: write ROS topics to a rosbag2 file (MCAP storage) with ``rosbags``, like ``ros2 bag record``.

Parameters: ``output`` (bag directory to create; must not exist), ``topics`` (string[]; empty = every
topic but /rosout and /parameter_events), ``discovery_period_s`` (how often to look for new topics).
Messages are stored as received (serialized CDR, subscribed raw), stamped with the receive time, so
``ros2 bag play`` and ``rosbags`` read them. Types outside the standard set (omnifleet_interfaces) are
registered from their installed .msg files.
"""
from __future__ import annotations

import importlib
import os
import signal
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from omnifleet_ros import qos as qos_table
from omnifleet_ros.node_runner import run_node

IGNORED = {'/rosout', '/parameter_events'}


def _message_class(type_name: str):
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def project_types() -> dict:
    """rosbags type definitions of every installed omnifleet_interfaces message."""
    types = {}
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        folder = Path(prefix) / 'share' / 'omnifleet_interfaces' / 'msg'
        for path in sorted(folder.glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(),
                                            f'omnifleet_interfaces/msg/{path.stem}'))
    return types


class Recorder(Node):
    def __init__(self):
        super().__init__('recorder')
        output = self.declare_parameter(
            'output', '', ParameterDescriptor(description='bag directory to create')).value
        self.wanted = set(self.declare_parameter(
            'topics', Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description='topics to record; empty = all')).value or [])
        period = self.declare_parameter('discovery_period_s', 0.5).value
        if not output:
            raise ValueError('output: give the bag directory to write, e.g. runs/demo/bag')
        if Path(output).exists():
            raise ValueError(f'output: {output} exists already; rosbag2 writes a new directory')
        Path(output).parent.mkdir(parents=True, exist_ok=True)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.typestore.register(project_types())
        self.writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.output = output
        self.connections = {}
        self.counts: dict[str, int] = {}
        self.create_timer(period, self._discover)
        self._discover()

    def _ensure_type(self, type_name: str) -> bool:
        if type_name in self.typestore.fielddefs:
            return True
        self.get_logger().warning(f'no definition known for {type_name}: not recorded')
        return False

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.connections or topic in IGNORED or not types:
                continue
            if self.wanted and topic not in self.wanted:
                continue
            if '/_action/' in topic:          # action internals: their types are not messages
                continue
            type_name = types[0]
            if not self._ensure_type(type_name):
                self.connections[topic] = None
                continue
            connection = self.writer.add_connection(topic, type_name, typestore=self.typestore)
            self.connections[topic] = connection
            self.counts[topic] = 0
            qos = qos_table.RECORD.profile()
            # Latched topics (the map) need a transient-local subscription to get their message.
            if any(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                   for info in self.get_publishers_info_by_topic(topic)):
                qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
            self.create_subscription(_message_class(type_name), topic,
                                     lambda data, t=topic: self._on_message(t, data), qos, raw=True)

    def _on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(self.connections[topic], self.get_clock().now().nanoseconds, data)
        if self.counts[topic] == 0:      # (a test waits for this: the bag holds the topic from here)
            print(f'recorder: first message on {topic}', flush=True)
        self.counts[topic] += 1

    def shutdown_hook(self) -> None:
        # Closing writes the bag's index and metadata.yaml, without which no reader opens it: a
        # second SIGINT/SIGTERM (the launcher's escalation) must not cut it short (after a 3 min,
        # 20-robot shift at load average 30 it took longer than the launcher's 5 s grace).
        previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.writer.close()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        total = sum(self.counts.values())
        print(f'recorder: wrote {total} messages on {len(self.counts)} topics to {self.output}',
              flush=True)


def main(argv=None) -> int:
    return run_node(Recorder, argv)


if __name__ == '__main__':
    raise SystemExit(main())
