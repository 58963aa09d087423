"""Starting and stopping a node process the same way everywhere.

``run_node(factory)`` initialises rclpy with the process arguments (so ``--ros-args -p ...`` work),
builds the node, prints a line ``<node name>: ready`` once its interfaces exist, spins, and on
Ctrl-C / SIGTERM calls the node's ``shutdown_hook()`` (stop the motors) before destroying it. The
signal only asks the spin loop to stop (between callbacks, within 0.1 s): rclpy's own handler would
invalidate the context under a running callback, whose publish then fails with a traceback. A
second signal interrupts at once.

The executor: a node started with ``run_node(..., events=True)`` (the nodes that follow high-rate
streams: bridges, navigate servers, localization, fleet planner, dock coordinator, task dispatcher)
spins on rclpy's
EventsExecutor where rclpy has it, with its tasks run by omnifleet_ros.events_executor (rclpy's own
busy-loops while a coroutine waits), driven by ``spin_once`` in a loop; others on the
SingleThreadedExecutor. Measured here (50
Odometry subscriptions, 1000 msgs/s): 142 us of CPU per message with the EventsExecutor against 281 us
with the SingleThreadedExecutor, 39 against 177 us for raw (undeserialized) subscriptions.
``OMNIFLEET_EXECUTOR=default`` or ``=events`` overrides the choice for every node of a process (the
A/B switch of bench/fleet_scaling.py).

The garbage collector: once the node is built, everything that exists (the imported modules, rclpy's
entities, the node's own state) is moved out of the collector's reach (``gc.freeze``), so that its
full collections, which stop the process while they walk every tracked object, walk only what came
after. Measured with a 100-robot fleet on this 2-core machine: without it one full collection
stopped a navigate server (25 robots' control loops) for 2.5 s, a mock bridge for 0.38 s and the
fleet planner for 0.29 s; with it no collection beyond the youngest generation ran during the run.
"""
from __future__ import annotations

import gc
import os
import signal
import sys
import traceback
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def executor_kind(events: bool) -> str:
    """'events' or 'default': the node's preference unless OMNIFLEET_EXECUTOR names one."""
    forced = os.environ.get('OMNIFLEET_EXECUTOR', '')
    if forced in ('events', 'default'):
        return forced
    return 'events' if events else 'default'


def make_executor(keep_going: bool = False, log=None, events: bool = False,
                  stopped: Callable[[], bool] = lambda: False):
    """(executor, spin function) for this process; see the module docstring. The spin function
    returns once ``stopped()`` is true (checked between callbacks) or rclpy shuts down.

    ``keep_going``: an exception escaping a callback is logged with ``log`` (traceback included) and
    spinning goes on, so that one bad message or a client vanishing mid-exchange does not end a node
    that supervises others (the fleet planner).
    """
    if executor_kind(events) == 'events':
        from omnifleet_ros.events_executor import PolledTasksEventsExecutor
        if PolledTasksEventsExecutor is not None:
            executor = PolledTasksEventsExecutor()
            return executor, _spin_loop(executor, keep_going, log, stopped)
    executor = SingleThreadedExecutor()
    return executor, _spin_loop(executor, keep_going, log, stopped)


def _spin_loop(executor, keep_going: bool, log, stopped: Callable[[], bool]):
    def spin():
        while rclpy.ok() and not stopped():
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
             keep_going: bool = False, events: bool = False) -> int:
    rclpy.init(args=sys.argv if argv is None else argv,
               signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    signals: list[int] = []

    def _stop(signum, _frame):
        signals.append(signum)
        if len(signals) > 1:                # asked twice: do not wait for the callback to end
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        node = factory()
        executor, spin = make_executor(keep_going, lambda text: node.get_logger().error(text),
                                       events, stopped=lambda: bool(signals))
        executor.add_node(node)
        gc.collect()
        gc.freeze()
        # One write: print() writes the text and its newline apart, and with PYTHONUNBUFFERED (the
        # launcher's children) a log line of another thread came between them once at load 28
        # ('bridge: ready[INFO] ...'): the launcher never saw the ready line.
        sys.stdout.write(f'{node.get_name()}: ready\n')
        sys.stdout.flush()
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
