"""omnifleet send-goal: send an action goal and print feedback and the result, like
``ros2 action send_goal ACTION TYPE 'YAML' [--feedback]``.

Exit codes: 0 the goal succeeded (status SUCCEEDED and error_code 0), 1 it was rejected, aborted,
canceled or failed, 2 bad arguments (unknown type, a goal field that does not fit), 3 no server (not
found, or it vanished while the goal ran: see below), 130 / 143 interrupted by SIGINT / SIGTERM (the
goal is canceled first, as ``ros2 action send_goal`` does on Ctrl-C, and its end is printed).

A server that vanishes mid-goal: while no feedback has come for SILENT_S, the result is asked
again every SILENT_S; a server that answers that it does not know the goal (it was restarted) or
that is no longer visible over DDS ends the wait with the reason (exit 3), instead of waiting for
ever. A goal request that is not answered (accepted or rejected) within ``--answer-timeout`` also
exits 3 with the reason: a server restarted a moment ago loses a request sent before it matched
this client.
"""
from __future__ import annotations

import math
import signal
import sys
import time

import yaml

from omnifleet_ros import qos
from omnifleet_ros.qos import ACTION_QOS

COMMAND = 'send-goal'
HELP = "send an action goal, e.g. send-goal /robot1/navigate_waypoints " \
       "omnifleet_interfaces/action/NavigateWaypoints '{waypoints: [{x: 1.0, y: 0.0, theta: 0.0}]}'"

SILENT_S = 3.0          # no feedback for this long: ask the server about the goal [s]
STATUS_NAMES = {0: 'UNKNOWN', 1: 'ACCEPTED', 2: 'EXECUTING', 3: 'CANCELING', 4: 'SUCCEEDED',
                5: 'CANCELED', 6: 'ABORTED'}


def add_arguments(parser) -> None:
    parser.add_argument('action_name', help='action name, e.g. /robot1/navigate_waypoints')
    parser.add_argument('action_type', help='e.g. omnifleet_interfaces/action/NavigateWaypoints')
    parser.add_argument('goal', nargs='?', default='{}', help='the goal in YAML (flow) syntax')
    parser.add_argument('-f', '--feedback', action='store_true', help='print feedback messages')
    parser.add_argument('--server-timeout', type=float, default=10.0,
                        help='seconds to wait for the action server (default 10)')
    parser.add_argument('--answer-timeout', type=float, default=30.0,
                        help='seconds to wait for the server to accept or reject the goal (default 30)')
    parser.add_argument('--timeout', type=float, default=0.0,
                        help='cancel the goal after this many seconds (default: wait forever)')


def _dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False).rstrip()


def run(args) -> int:
    if not (math.isfinite(args.answer_timeout) and args.answer_timeout > 0):
        print(f'--answer-timeout: must be a finite number > 0 s, got {args.answer_timeout}',
              file=sys.stderr)
        return 2
    from omnifleet_ros.msg_yaml import (FieldError, fill_message, goal_fingerprint,
                                       import_interface, load_yaml, message_to_data)
    try:
        action_type = import_interface(args.action_type)
        data = load_yaml(args.goal)
        goal = fill_message(action_type.Goal(), data if data is not None else {})
    except yaml.YAMLError as exc:
        print(f'The goal is not valid YAML: {exc}', file=sys.stderr)
        return 2
    except FieldError as exc:
        print(f'Failed to populate message fields: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(str(exc), file=sys.stderr)
        return 2

    import rclpy
    from rclpy.action import ActionClient
    from omnifleet_interfaces.msg import GoalRejection

    from action_msgs.msg import GoalStatus

    interrupted = []

    def on_signal(signum, _frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    from rclpy.signals import SignalHandlerOptions
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = rclpy.create_node('omnifleet_send_goal')
    client = ActionClient(node, action_type, args.action_name, **ACTION_QOS)
    goal_handle = None
    future = None
    try:
        digest = goal_fingerprint(goal)
        rejections: list[str] = []
        action = args.action_name.rstrip('/')
        qos.subscription(node, GoalRejection, f'{action}/rejections', qos.rejections_key(action),
                         'client', lambda m: rejections.append(m.reason) if m.goal_sha256 == digest
                         else None)
        if not client.wait_for_server(timeout_sec=args.server_timeout):
            print(f'Action server {args.action_name} not available after {args.server_timeout} s '
                  f'(is the robot launched? same ROS_DOMAIN_ID?)', file=sys.stderr)
            return 3
        # Give the rejection subscription a moment to match the server's publisher.
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and node.count_publishers(
                f'{args.action_name.rstrip("/")}/rejections') == 0:
            rclpy.spin_once(node, timeout_sec=0.05)

        last_heard = [time.monotonic()]

        def on_feedback(msg):
            last_heard[0] = time.monotonic()
            if args.feedback:
                print('Feedback:\n' + '\n'.join('  ' + line for line in
                                                _dump(message_to_data(msg.feedback)).splitlines()),
                      flush=True)

        print(f'Sending goal:\n' + '\n'.join('  ' + l for l in _dump(message_to_data(goal)).splitlines()),
              flush=True)
        future = client.send_goal_async(goal, feedback_callback=on_feedback)
        rclpy.spin_until_future_complete(node, future, timeout_sec=args.answer_timeout)
        if not future.done():
            print(f'No answer to the goal from {args.action_name} within {args.answer_timeout:g} s '
                  f'(--answer-timeout): the request was lost (a server restarted a moment ago loses '
                  f'requests sent before it matched this client) or the server is stuck; the goal '
                  f'may still start if the request is only late', file=sys.stderr, flush=True)
            future = None
            return 3
        goal_handle = future.result()
        if not goal_handle.accepted:
            future = None
            deadline = time.monotonic() + 1.5
            while not rejections and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            reason = rejections[0] if rejections else 'no reason published by the server'
            print(f'Goal was rejected: {reason}', flush=True)
            return 1
        print(f'Goal accepted with ID: {bytes(goal_handle.goal_id.uuid).hex()}', flush=True)
        result_future = goal_handle.get_result_async()
        start = time.monotonic()
        last_heard[0] = start
        asked = start
        probes = []
        while not result_future.done():
            rclpy.spin_once(node, timeout_sec=0.1)
            now = time.monotonic()
            lost = ''
            for probe in [p for p in probes if p.done()]:
                probes.remove(probe)
                if probe.result().status == GoalStatus.STATUS_UNKNOWN:
                    lost = 'it answers that it does not know the goal (the server was restarted?)'
                else:
                    result_future = probe       # the goal's end, answered to the probe
            if result_future.done():
                break
            if not lost and now - last_heard[0] > SILENT_S and now - asked > SILENT_S:
                asked = now
                if not client.server_is_ready():
                    lost = 'it is no longer visible over DDS'
                else:
                    probes.append(goal_handle.get_result_async())
            if lost:
                print(f'Action server {args.action_name} lost the goal: no feedback for '
                      f'{now - last_heard[0]:.1f} s and {lost}; the result is unknown',
                      file=sys.stderr, flush=True)
                goal_handle = future = None
                return 3
            if args.timeout and time.monotonic() - start > args.timeout:
                print(f'No result after {args.timeout} s: canceling the goal', flush=True)
                cancel = goal_handle.cancel_goal_async()
                rclpy.spin_until_future_complete(node, cancel, timeout_sec=5.0)
                rclpy.spin_until_future_complete(node, result_future, timeout_sec=10.0)
                break
        if not result_future.done():
            print('No result received', file=sys.stderr)
            return 1
        response = result_future.result()
        result = message_to_data(response.result)
        print('Result:\n' + '\n'.join('  ' + line for line in _dump(result).splitlines()))
        status = STATUS_NAMES.get(response.status, str(response.status))
        print(f'Goal finished with status: {status}', flush=True)
        ok = status == 'SUCCEEDED' and int(result.get('error_code', 0) or 0) == 0
        goal_handle = future = None
        return 0 if ok else 1
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, signal.SIG_IGN)      # the cancel is not interrupted in turn
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        what = signal.Signals(interrupted[0]).name if interrupted else 'SIGINT'
        if goal_handle is None and future is not None:
            # Interrupted while the goal was on its way: its answer decides what to cancel.
            rclpy.spin_until_future_complete(node, future, timeout_sec=3.0)
            if future.done():
                goal_handle = future.result()
        if goal_handle is not None and goal_handle.accepted:
            print(f'{what}: canceling the goal', flush=True)
            cancel = goal_handle.cancel_goal_async()
            rclpy.spin_until_future_complete(node, cancel, timeout_sec=3.0)
            result_future = goal_handle.get_result_async()
            rclpy.spin_until_future_complete(node, result_future, timeout_sec=5.0)
            if result_future.done():
                status = STATUS_NAMES.get(result_future.result().status, '?')
                print(f'Goal finished with status: {status}', flush=True)
            else:
                print('No answer to the cancel within 5 s', file=sys.stderr, flush=True)
        return 128 + (interrupted[0] if interrupted else signal.SIGINT)
    finally:
        client.destroy()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
