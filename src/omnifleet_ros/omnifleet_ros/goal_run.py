"""One navigate goal on a freshly launched simulated robot, watched on its ground truth.

For the tests and benchmarks that compare launch modes (``--sim``, ``--sim-serial``) on one goal
(test/test_sim_serial_square.py, bench/sim_serial_tracking.py): ``run_goal_on_launch`` starts
``omnifleet launch MODE --scenario FILE --noise NOISE --seed SEED --localization LOC`` in a DDS domain
of its own, waits for the launcher's ready line and for the robot's first ``/<robot>/ground_truth``,
sends the goal to ``/<robot>/navigate_waypoints`` with ``omnifleet send-goal``, records the ground
truth (map frame, with its stamps) and the serial bridge's link diagnostics until the truth is
stamped 1 s after send-goal ended, and ends every process it started by its pid. Judging the track
is omnifleet_core.tracking's (``truth_figures``): this module only runs and records.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from omnifleet_core.geometry import Pose2D
from omnifleet_ros import qos
from omnifleet_ros.testing import Process, omnifleet_command, ros_env, unique_domain_id

GOAL_TYPE = 'omnifleet_interfaces/action/NavigateWaypoints'


def navigate_goal_yaml(waypoints: Sequence[Pose2D], max_speed_mps: float, controller: str = '') -> str:
    """A NavigateWaypoints goal (map frame) in the YAML ``send-goal`` takes."""
    if not waypoints:
        raise ValueError('waypoints: need at least one waypoint')
    body = ', '.join(f'{{x: {p.x!r}, y: {p.y!r}, theta: {p.theta!r}}}' for p in waypoints)
    extra = f', controller: {controller}' if controller else ''
    return f'{{waypoints: [{body}], max_speed_mps: {float(max_speed_mps)!r}{extra}}}'


@dataclass
class GoalRun:
    """What one goal did: send-goal's verdict, and the robot's true track."""

    code: int | None = None                  # send-goal's exit code (0: the goal succeeded)
    out: str = ''                            # send-goal's output tail
    track: list[Pose2D] = field(default_factory=list, repr=False)   # /<robot>/ground_truth, map frame
    stamps_s: list[float] = field(default_factory=list, repr=False)  # their header stamps [s]
    diag: dict = field(default_factory=dict)            # the last serial link diagnostics (if any)
    duration_s: float = 0.0                  # goal sent -> send-goal ended (wall clock)
    log: str = ''                            # the launcher's output tail

    @property
    def truth(self) -> Pose2D | None:
        """The robot's last true pose."""
        return self.track[-1] if self.track else None


def run_goal_on_launch(mode: Sequence[str], scenario: str | Path, goal: str, *, noise: str = 'realistic',
                       seed: int = 0, localization: str = 'odom', robot: str = 'robot1',
                       timeout_s: float = 120.0, ready_timeout_s: float = 120.0) -> GoalRun:
    """Launch the one robot ``robot`` of ``scenario`` with ``mode`` (e.g. ``['--sim']``, or
    ``['--sim-serial', '--serial-faults', 'corrupt=0.01']``), send ``goal`` (see
    ``navigate_goal_yaml``) and record its ground truth until it is stamped 1 s after send-goal ended
    (send-goal's own ``--timeout`` is ``timeout_s``; this waits at most 30 s more for it to end). Raises if the launcher does not
    become ready or the robot publishes no ground truth; a failed goal is ``code != 0``."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    from omnifleet_ros.conversions import odometry_to_pose

    domain = unique_domain_id()
    env = ros_env(domain)
    launcher = Process(omnifleet_command('launch', *mode, '--scenario', str(scenario), '--noise', noise,
                                         '--seed', str(seed), '--localization', localization),
                       env, 'launch')
    ctx = rclpy.Context()
    run = GoalRun()
    link_status = f'{robot}/bridge: link'

    def on_truth(msg) -> None:
        run.track.append(odometry_to_pose(msg))
        run.stamps_s.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name == link_status:
                run.diag = {kv.key: kv.value for kv in status.values}

    try:
        launcher.wait_for_line(r'\[launch\] ready: 1 simulated robot', ready_timeout_s)
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node(f'goal_run_probe_{domain}', context=ctx)   # two runs in one process
        qos.subscription(node, Odometry, f'/{robot}/ground_truth', 'ground_truth', 'judge', on_truth)
        qos.subscription(node, DiagnosticArray, '/diagnostics', 'diagnostics', 'view', on_diagnostics)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        # The track must hold the start: the goal goes out once the probe hears the ground truth.
        deadline = time.monotonic() + 30.0
        while not run.track:
            if time.monotonic() > deadline:
                raise TimeoutError(f'no /{robot}/ground_truth within 30 s of ready:\n'
                                   f'{launcher.output_tail(40)}')
            executor.spin_once(timeout_sec=0.05)
        start = time.monotonic()
        with Process(omnifleet_command('send-goal', f'/{robot}/navigate_waypoints', GOAL_TYPE, goal,
                                       '--server-timeout', '30', '--timeout', str(timeout_s)),
                     env, 'send-goal') as sender:
            while sender.proc.poll() is None and time.monotonic() - start < timeout_s + 30:
                executor.spin_once(timeout_sec=0.05)
            run.code = sender.proc.poll()
            run.duration_s = time.monotonic() - start
            run.out = sender.output_tail()
        # Truth stamped 1 s after the goal ended (the robot at rest; on a starved machine the probe's
        # queue may be behind), and the link's last diagnostics.
        ended = time.time()
        deadline = time.monotonic() + 20.0
        while run.stamps_s[-1] < ended + 1.0:
            if time.monotonic() > deadline:
                raise TimeoutError(f'no /{robot}/ground_truth stamped after the goal ended (+1 s) within '
                                   f'20 s:\n{launcher.output_tail(40)}')
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
        run.log = launcher.output_tail(40)
        return run
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)
        launcher.stop(timeout_s=10)
