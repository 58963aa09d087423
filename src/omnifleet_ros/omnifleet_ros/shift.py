"""The shift's client over ROS 2: sends a task stream (omnifleet_core.fleet.shift.task_stream) through
/fleet/task at each task's time while the robots move, follows each task's feedback and result, and
keeps a TaskRecord per task (times in seconds from the shift's start, on the wall clock that also
stamps the bag: ``start_ns`` + seconds).

After the last task is sent the client waits (``drain_s``) for every accepted task to end; a task
still open then is canceled and left recorded as open (the report counts it as unaccounted).
"""
from __future__ import annotations

import time

from omnifleet_interfaces.action import ExecuteTask
from omnifleet_interfaces.msg import Waypoint
from rclpy.action import ActionClient

from omnifleet_core.fleet.shift import StreamTask, TaskRecord, busy_intervals
from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros.qos import ACTION_QOS
from omnifleet_ros.ros_session import RosSession
from omnifleet_ros.task_dispatcher import FEEDBACK_QOS, TASK_ACTION


def _goal(task: StreamTask) -> ExecuteTask.Goal:
    s = task.spec
    return ExecuteTask.Goal(pickup=Waypoint(x=float(s.pickup[0]), y=float(s.pickup[1]),
                                            theta=float(s.pickup[2])),
                            dropoff=Waypoint(x=float(s.dropoff[0]), y=float(s.dropoff[1]),
                                             theta=float(s.dropoff[2])),
                            priority=int(s.priority), earliest_start_s=float(s.earliest_start_s),
                            needs_pair=bool(s.needs_pair), name=s.name)


class _Tracked:
    def __init__(self, record: TaskRecord, goal):
        self.record, self.goal = record, goal
        self.handle = None
        self.feedback: list = []          # (t, state, robots)
        self.result_future = None


class ShiftClient(RosSession):
    def __init__(self, domain_id: int | None = None, log=print):
        super().__init__('omnifleet_shift', domain_id, spin_period_s=0.02, handle_signals=False)
        self.client = ActionClient(self.node, ExecuteTask, TASK_ACTION,
                                   feedback_sub_qos_profile=FEEDBACK_QOS, **ACTION_QOS)
        self._action_clients.append(self.client)
        self.watch_rejections(TASK_ACTION)
        self.log = log
        self.start_ns = 0
        self.tracked: list[_Tracked] = []

    def now_s(self) -> float:
        return (time.time_ns() - self.start_ns) * 1e-9

    def run(self, stream: list[StreamTask], shift_s: float, drain_s: float,
            progress_every_s: float = 15.0) -> list[TaskRecord]:
        """Send ``stream`` over ``shift_s`` seconds, then wait up to ``drain_s`` for the accepted
        tasks to end; returns every task's record."""
        self.wait_for_servers(60.0)
        self.start_ns = time.time_ns()
        pending = list(stream)
        next_progress = progress_every_s
        while True:
            now = self.now_s()
            while pending and pending[0].at_s <= now:
                self._send(pending.pop(0), now)
            self.executor.spin_once(timeout_sec=self.spin_period_s)
            if now >= next_progress:
                next_progress += progress_every_s
                self.log(self.summary())
            if not pending and now >= shift_s:
                break
        self.log(f'shift over after {self.now_s():.0f} s: {len(self.tracked)} task(s) sent; waiting '
                 f'up to {drain_s:.0f} s for the open ones')
        deadline = time.monotonic() + drain_s
        while time.monotonic() < deadline and self._open():
            self.executor.spin_once(timeout_sec=self.spin_period_s)
            if self.now_s() >= next_progress:
                next_progress += progress_every_s
                self.log(self.summary())
        still = self._open()
        for tr in still:                 # open past the drain: canceled, and counted as open
            if tr.handle is not None and tr.handle.accepted:
                tr.handle.cancel_goal_async()
        if still:
            self.spin_for(2.0)
        return [self._finish(tr) for tr in self.tracked]

    def summary(self) -> str:
        recs = [tr.record for tr in self.tracked]
        states: dict[str, int] = {}
        for tr in self.tracked:
            if tr.record.state:
                key = tr.record.state
            elif tr.handle is None:
                key = 'sent'
            elif not tr.handle.accepted:
                key = 'rejected'
            else:
                key = tr.feedback[-1][1] if tr.feedback else 'accepted'
            states[key] = states.get(key, 0) + 1
        return (f'{self.now_s():.0f} s: {len(recs)} sent; '
                + ', '.join(f'{n} {k}' for k, n in sorted(states.items())))

    def _open(self) -> list[_Tracked]:
        return [tr for tr in self.tracked if tr.handle is None
                or (tr.handle.accepted and not tr.record.state)]

    def _send(self, task: StreamTask, now: float) -> None:
        record = TaskRecord(task.spec.name, task.spec.needs_pair, now, pickup=task.spec.pickup,
                            dropoff=task.spec.dropoff)
        tr = _Tracked(record, _goal(task))
        self.tracked.append(tr)
        future = self.client.send_goal_async(
            tr.goal, feedback_callback=lambda m, tr=tr: tr.feedback.append(
                (self.now_s(), m.feedback.state, list(m.feedback.robots))))
        future.add_done_callback(lambda f, tr=tr: self._on_answer(tr, f))

    def _on_answer(self, tr: _Tracked, future) -> None:
        handle = future.result() if future.exception() is None else None
        if handle is None:
            tr.record.rejected_reason = f'no answer: {future.exception()}'
            tr.handle = _Refused()
            return
        tr.handle = handle
        if not handle.accepted:
            tr.record.rejected_reason = self._reason(tr.goal) or 'rejected (no reason heard yet)'
            self.log(f'{tr.record.name} rejected: {tr.record.rejected_reason}')
            return
        tr.record.accepted, tr.record.accepted_s = True, self.now_s()
        tr.result_future = handle.get_result_async()
        tr.result_future.add_done_callback(lambda f, tr=tr: self._on_result(tr, f))

    def _on_result(self, tr: _Tracked, future) -> None:
        r = future.result().result
        rec = tr.record
        rec.state, rec.error_msg, rec.robots = r.state or 'failed', r.error_msg, list(r.robots)
        rec.attempts = int(r.attempts)
        rec.ended_s = self.now_s()
        detail = f': {r.error_msg}' if r.error_msg else ''
        self.log(f'{rec.name} {rec.state} by {", ".join(rec.robots) or "-"} after '
                 f'{rec.ended_s - rec.accepted_s:.1f} s{detail}')

    def _reason(self, goal) -> str:
        """The dispatcher's published reason for rejecting ``goal`` (no spinning: called from
        callbacks)."""
        digest = goal_fingerprint(goal)
        return next((r.reason for r in self.rejections if r.goal_sha256 == digest), '')

    def _finish(self, tr: _Tracked) -> TaskRecord:
        rec = tr.record
        if not rec.accepted and rec.rejected_reason.startswith('rejected (no reason'):
            rec.rejected_reason = self._reason(tr.goal) or rec.rejected_reason
        if tr.handle is None:
            rec.rejected_reason = 'never answered'
        rec.busy = [list(b) for b in busy_intervals(tr.feedback, rec.ended_s)]
        return rec


class _Refused:
    accepted = False
