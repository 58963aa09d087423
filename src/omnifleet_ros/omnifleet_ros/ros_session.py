"""A client-side ROS session: its own context (and domain), one node, one executor, and blocking
helpers that always have a timeout. The base of the mission client and of the tests' clients, so a
hung server fails fast with a message naming what was awaited instead of blocking forever."""
from __future__ import annotations

import time
from typing import Callable

import rclpy
from omnifleet_interfaces.msg import GoalRejection
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros import qos
from omnifleet_ros.qos import ACTION_QOS


class RosSession:
    """Owns an rclpy context with one node; ``spin_*`` methods spin only that node.

    ``domain_id=None`` uses ROS_DOMAIN_ID from the environment. ``handle_signals=False`` leaves
    SIGINT/SIGTERM to the caller (a CLI that cancels its goals on Ctrl-C).
    """

    def __init__(self, node_name: str, domain_id: int | None = None, spin_period_s: float = 0.05,
                 handle_signals: bool = True):
        self.context = Context()
        kwargs = {} if handle_signals else {'signal_handler_options': SignalHandlerOptions.NO}
        if domain_id is not None:
            kwargs['domain_id'] = domain_id
        rclpy.init(context=self.context, **kwargs)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spin_period_s = spin_period_s
        self.rejections: list[GoalRejection] = []
        self._rejection_topics: set[str] = set()
        self._action_clients: list[ActionClient] = []
        self._results: dict[bytes, object] = {}      # goal id -> its result future (goal_response)

    def action_client(self, action_type, name: str, watch_rejections: bool = True) -> ActionClient:
        """An action client on this session's node (destroyed by ``close``); by default also
        collects the server's published rejection reasons."""
        client = ActionClient(self.node, action_type, name, **ACTION_QOS)
        self._action_clients.append(client)
        if watch_rejections:
            self.watch_rejections(name)
        return client

    def wait_for_servers(self, timeout_s: float) -> None:
        """Spin until this node has matched the server of every client made by ``action_client``:
        a goal sent before that is lost, whatever another node already sees."""
        self.spin_while_not(lambda: all(c.server_is_ready() for c in self._action_clients),
                            timeout_s, lambda: 'action servers ' + ', '.join(
                                c._action_name for c in self._action_clients
                                if not c.server_is_ready()) + ' not visible')

    def goal_response(self, future, timeout_s: float, what: str = 'goal response'):
        """Spin until a ``send_goal_async`` future is done; an accepted goal's result is asked for
        at once (kept for ``goal_result``): a server keeps a finished goal's result for only its
        result_timeout (rclpy: 10 s), so a client that asks only later, after waiting on something
        else, gets STATUS_UNKNOWN."""
        handle = self.spin_until(future, timeout_s, what)
        if handle.accepted:
            self._results[bytes(handle.goal_id.uuid)] = handle.get_result_async()
        return handle

    def goal_result(self, handle, timeout_s: float, what: str = 'result'):
        """Spin until the result of an accepted goal (asked for at acceptance by ``goal_response``)."""
        future = self._results.get(bytes(handle.goal_id.uuid)) or handle.get_result_async()
        return self.spin_until(future, timeout_s, what)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=self.spin_period_s)

    def spin_until(self, future, timeout_s: float, what: str = 'answer'):
        """Spin until ``future`` is done and return its result; TimeoutError names ``what``."""
        end = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > end:
                raise TimeoutError(f'{what}: none within {timeout_s:.0f} s')
            self.executor.spin_once(timeout_sec=self.spin_period_s)
        return future.result()

    def spin_while_not(self, ready: Callable[[], bool], timeout_s: float,
                       what: str | Callable[[], str]) -> None:
        """Spin until ``ready()`` is true; TimeoutError says what was not ready (``what`` may be a
        callable, evaluated at the timeout, to report the state seen)."""
        end = time.monotonic() + timeout_s
        while not ready():
            if time.monotonic() > end:
                text = what() if callable(what) else what
                raise TimeoutError(f'{text} within {timeout_s:.0f} s')
            self.executor.spin_once(timeout_sec=0.1)

    def watch_rejections(self, action_name: str) -> None:
        """Subscribe to ``<action_name>/rejections``, where our servers publish why they rejected a
        goal (a ROS 2 goal response carries no reason); collected in ``self.rejections``."""
        if action_name not in self._rejection_topics:
            self._rejection_topics.add(action_name)
            qos.subscription(self.node, GoalRejection, f'{action_name}/rejections',
                             qos.rejections_key(action_name), 'client', self.rejections.append)

    def rejection_reason(self, goal, timeout_s: float = 5.0, action_name: str | None = None) -> str:
        """The published reason for rejecting ``goal`` (matched by its fingerprint)."""
        digest = goal_fingerprint(goal)
        end = time.monotonic() + timeout_s
        while True:
            for r in self.rejections:
                if r.goal_sha256 == digest and action_name in (None, r.action_name):
                    return r.reason
            if time.monotonic() > end:
                raise TimeoutError('no rejection reason published for the goal')
            self.executor.spin_once(timeout_sec=self.spin_period_s)

    def set_speed_scales(self, bridge_node: str, scales: list[float], timeout_s: float = 10.0) -> None:
        """Set a mock_bridge's live speed_scales parameter (one factor per robot it hosts: the
        simulated wheels run at that fraction of their speed)."""
        client = self.node.create_client(SetParameters, f'/{bridge_node}/set_parameters')
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f'/{bridge_node}/set_parameters not available')
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               double_array_value=[float(s) for s in scales])
        request = SetParameters.Request(parameters=[ParameterMsg(name='speed_scales', value=value)])
        response = self.spin_until(client.call_async(request), timeout_s, 'set_parameters')
        if not response.results[0].successful:
            raise RuntimeError(f'speed_scales refused: {response.results[0].reason}')
        self.node.destroy_client(client)

    def close(self) -> None:
        """Destroy the action clients and the node, and shut the context down."""
        for client in self._action_clients:
            client.destroy()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
