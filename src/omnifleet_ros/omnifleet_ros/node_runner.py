"""Starting and stopping a node process the same way everywhere.

``run_node(factory)`` initialises rclpy with the process arguments (so ``--ros-args -p ...`` work),
builds the node, prints a line ``<node name>: ready`` once its interfaces exist, spins, and on
Ctrl-C / SIGTERM calls the node's ``shutdown_hook()`` (stop the motors) before destroying it.

The executor: ``OMNIFLEET_EXECUTOR=events`` uses ``rclpy.experimental.EventsExecutor`` (about half
the CPU per callback, see docs/ros2-from-pypi.md), driven by ``spin_once`` in a loop because its
``spin()`` busy-loops in these wheels; anything else (the default) the SingleThreadedExecutor.
bench/fleet_scaling.py measures both.
"""
from __future__ import annotations

import os
import signal
import sys
import traceback
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def make_executor(keep_going: bool = False, log=None):
    """(executor, spin function) for this process; see the module docstring.

    ``keep_going``: an exception escaping a callback is logged with ``log`` (traceback included) and
    spinning goes on, so that one bad message or a client vanishing mid-exchange does not end a node
    that supervises others (the fleet planner).
    """
    if os.environ.get('OMNIFLEET_EXECUTOR', '') == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            EventsExecutor = None
        if EventsExecutor is not None:
            executor = EventsExecutor()
            return executor, _spin_loop(executor, keep_going, log)
    executor = SingleThreadedExecutor()
    return executor, (_spin_loop(executor, keep_going, log) if keep_going else executor.spin)


def _spin_loop(executor, keep_going: bool, log):
    def spin():
        while rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception:  # noqa: BLE001 - see make_executor(keep_going)
                if not keep_going:
                    raise
                if log is not None:
                    log(f'callback failed, going on:\n{traceback.format_exc()}')
    return spin


def run_node(factory: Callable[[], Node], argv: list[str] | None = None,
             keep_going: bool = False) -> int:
    rclpy.init(args=sys.argv if argv is None else argv)
    node = None
    code = 0

    def _terminate(signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    try:
        node = factory()
        executor, spin = make_executor(keep_going, lambda text: node.get_logger().error(text))
        executor.add_node(node)
        print(f'{node.get_name()}: ready', flush=True)
        spin()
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
