"""RosSession asks for an accepted goal's result at acceptance: a server keeps a finished goal's
result only for its result_timeout (rclpy's default: 10 s), and a client that asks later (a test
waiting for a restarted node first, at load 17) got STATUS_UNKNOWN with an empty result."""
from __future__ import annotations

import pytest
from action_msgs.msg import GoalStatus
from omnifleet_interfaces.action import FleetMove
from rclpy.action import ActionServer

from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.testing import unique_domain_id

pytestmark = pytest.mark.timeout(60)


def test_a_result_asked_for_after_the_servers_result_timeout_is_still_the_result():
    session = RosSession('test_results', unique_domain_id())
    try:
        def execute(goal_handle):
            goal_handle.succeed()
            return FleetMove.Result(error_msg='done')
        server = ActionServer(session.node, FleetMove, '/results_test', execute_callback=execute,
                              result_timeout=1)
        client = session.action_client(FleetMove, '/results_test', watch_rejections=False)
        session.wait_for_servers(20)
        handle = session.goal_response(client.send_goal_async(FleetMove.Goal(robots=['r'])), 20)
        assert handle.accepted
        session.spin_for(3.0)            # the goal ended, and the server dropped its result
        response = session.goal_result(handle, 20)
        assert response.status == GoalStatus.STATUS_SUCCEEDED
        assert response.result.error_msg == 'done'
        # What a client asking only now gets: the server no longer knows the goal.
        assert session.spin_until(handle.get_result_async(), 20).status == GoalStatus.STATUS_UNKNOWN
        server.destroy()
    finally:
        session.close()
