"""The EventsExecutor with polled tasks: coroutines complete, waiting costs no busy loop, timers and
subscriptions still run, a failing task raises in the spin loop."""
from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.task import Future
from std_msgs.msg import Int32

from omnifleet_ros.events_executor import PolledTasksEventsExecutor
from omnifleet_ros.testing import unique_domain_id

pytestmark = pytest.mark.skipif(PolledTasksEventsExecutor is None,
                                reason='this rclpy has no EventsExecutor')


@pytest.fixture
def node_and_executor():
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    node = rclpy.create_node('events_executor_test', context=context)
    executor = PolledTasksEventsExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def spin_for(executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def test_a_waiting_coroutine_completes_without_a_busy_loop(node_and_executor):
    node, executor = node_and_executor
    future = Future()
    done_at = []

    async def waiter():
        value = await future
        done_at.append(time.monotonic())
        return value + 1

    task = executor.create_task(waiter())
    ticks = []
    node.create_timer(0.05, lambda: ticks.append(time.monotonic()))
    set_at = []

    def complete():
        if not future.done():
            set_at.append(time.monotonic())
            future.set_result(41)
    node.create_timer(1.0, complete)
    cpu0 = time.process_time()
    spin_for(executor, 1.5)
    cpu = time.process_time() - cpu0
    assert task.done() and task.result() == 42
    assert done_at[0] - set_at[0] < 0.05, 'the coroutine resumed late'
    # rclpy's own EventsExecutor spins a core while the task waits (about 1.5 s of CPU here).
    assert cpu < 0.5, f'{cpu:.2f} s of CPU in 1.5 s while one task waited'
    assert 25 <= len(ticks) <= 31, f'{len(ticks)} ticks of a 20 Hz timer in 1.5 s'


def test_subscriptions_run_and_a_failing_task_raises_in_the_loop(node_and_executor):
    node, executor = node_and_executor
    got = []
    node.create_subscription(Int32, 'numbers', lambda m: got.append(m.data), 10)
    pub = node.create_publisher(Int32, 'numbers', 10)
    end = time.monotonic() + 10.0
    while not got and time.monotonic() < end:
        pub.publish(Int32(data=7))
        executor.spin_once(timeout_sec=0.05)
    assert got and got[0] == 7

    def fail():
        raise ValueError('boom')
    executor.create_task(fail)
    with pytest.raises(ValueError, match='boom'):
        spin_for(executor, 0.2)
    assert executor.pending_tasks == 0


def test_action_goals_feedback_and_results_go_through_without_asyncio(node_and_executor):
    """A goal, its feedback and its result between an action server and client on this executor
    (their waitables' execute() run by run_to_completion), and asyncio.run left as it was."""
    import asyncio

    from omnifleet_interfaces.action import NavigateWaypoints
    from rclpy.action import ActionClient, ActionServer

    from omnifleet_ros import events_executor
    assert asyncio.run is not events_executor.run_to_completion
    node, executor = node_and_executor

    async def execute(goal_handle):
        for i in range(3):
            fb = NavigateWaypoints.Feedback()
            fb.current_waypoint_index = i
            goal_handle.publish_feedback(fb)
            wait = Future()

            def wake(wait=wait):
                if not wait.done():
                    wait.set_result(None)
            timer = node.create_timer(0.05, lambda: wake())
            await wait
            node.destroy_timer(timer)
        goal_handle.succeed()
        return NavigateWaypoints.Result(duration_s=1.5)

    ActionServer(node, NavigateWaypoints, 'nav', execute_callback=execute)
    client = ActionClient(node, NavigateWaypoints, 'nav')
    end = time.monotonic() + 10.0
    while not client.server_is_ready() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    feedback = []
    sent = client.send_goal_async(NavigateWaypoints.Goal(),
                                  feedback_callback=lambda m: feedback.append(m.feedback))
    result = None
    while time.monotonic() < end and result is None:
        executor.spin_once(timeout_sec=0.05)
        if sent.done() and sent.result().accepted:
            future = sent.result().get_result_async()
            while not future.done() and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            result = future.result() if future.done() else None
    assert result is not None, 'no result within 10 s'
    assert result.result.duration_s == 1.5
    assert [f.current_waypoint_index for f in feedback] == [0, 1, 2]
    with pytest.raises(RuntimeError, match='suspended'):
        async def suspends():
            await Future()
        events_executor.run_to_completion(suspends())
