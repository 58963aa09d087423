"""Starting and stopping a node process the same way everywhere.

``run_node(factory)`` initialises rclpy with the process arguments (so ``--ros-args -p ...`` work),
builds the node, prints a line ``<node name>: ready`` once its interfaces exist, spins, and on
Ctrl-C / SIGTERM calls the node's ``shutdown_hook()`` (stop the motors) before destroying it.
"""
from __future__ import annotations

import signal
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def run_node(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    rclpy.init(args=sys.argv if argv is None else argv)
    node = None
    code = 0

    def _terminate(signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        print(f'{node.get_name()}: ready', flush=True)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that fails to start says why, then exits non-zero
        print(f'{getattr(node, "get_name", lambda: "node")()}: error: {exc}', file=sys.stderr,
              flush=True)
        code = 1
        if not isinstance(exc, (ValueError, RuntimeError)):
            raise
    finally:
        if node is not None:
            hook = getattr(node, 'shutdown_hook', None)
            if hook is not None:
                try:
                    hook()
                except Exception:  # shutdown must go on
                    pass
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
