"""task_dispatcher: the fleet's transport tasks over ROS (a thin node over omnifleet_core.fleet.tasks).

Serves ``/fleet/task`` (omnifleet_interfaces/action/ExecuteTask): a goal is a task (pick-up and drop-off
points of the map, priority, earliest start, needs_pair); it is checked in the goal callback
(omnifleet_core.fleet.tasks.check_task; a rejected goal's reason, naming the field, goes to
``/fleet/task/rejections`` as omnifleet_interfaces/GoalRejection) and queued when accepted. At every tick
(5 Hz) the allocator (``allocator``: ``nearest``, omnifleet_core.fleet.tasks.TaskAllocator, or
``baseline``) gives waiting tasks to the robots the fleet says are idle (``/fleet/robot_modes``) and
this node holds no task for, and each task is executed by the fleet's own actions:

- a single-robot task: a FleetMove of its robot to the pick-up (``to_pickup``; ``loaded`` when it
  arrives), then to the drop-off (``to_dropoff``; ``delivered`` when it arrives);
- a pair task: one FleetMove takes robot_a to the pick-up and robot_b to the cell two cells on robot_a's
  left (omnifleet_core.fleet.tasks.partner_cell), robot_b docks to robot_a laterally (``/fleet/dock``;
  ``loaded`` at the latch), a FleetMove of the pair by its name takes the pair's reference point (midway
  between the two) to the drop-off, and ``/fleet/undock`` releases them (``delivered``).

A FleetMove whose goal cell is held by an idle robot without a task takes that robot along to the
nearest cell no robot and no open task uses (it makes room). A FleetMove rejected because the fleet is
busy (one FleetMove at a time, or the robot is moving for another goal) is sent again at the next tick;
one rejected for another reason is sent again up to ``max_rejections`` times, then the task is re-queued.
A step that fails re-queues the task (its robot keeps no task; a docked pair is undocked first, and
a failed undock at the drop-off ends the task delivered, saying the pair stays docked: the steps and
what each one's end does next are omnifleet_core.fleet.task_run); a pair a task left docked is sent
``/fleet/undock`` again after 5 s, then after a back-off doubling up to 60 s, until it comes apart
(task_run.StrandedPairs, logged at each retry). Both robots of an undock stand off their cells'
centres: each is sent a FleetMove to its own cell's centre, one at a time, before it takes a task
(omnifleet_core.fleet.parking). After ``max_attempts`` starts the
task fails with the last reason. A robot the fleet reports unresponsive while it serves a task (its nodes
died) loses the task: it is re-queued at once and taken by another robot (never silently dropped).

An ExecuteTask goal stays ACCEPTED while its task is open and is executed when the task ends (see
_Goal: no execute coroutine waits). Cancel (of a queued or an active task): a waiting task ends canceled at the next tick; an active one has
its running FleetMove (or dock) canceled, which stops the robot, and ends canceled when that goal ends
(a coupled pair is undocked first). Feedback: the task's state, robots, queue position and detail,
when it changes. Result: delivered (error_code 0), failed or canceled, with the reason, the robots and
the times from acceptance (assigned, loaded, ended).

``/fleet/tasks`` (omnifleet_interfaces/TaskQueue, transient local, depth 1): every open task in serving
order and the last finished ones, published at every change (at most once per tick).

Parameters: robots (string[]), map (path; empty = the default warehouse), cell_size_m, pose_topic,
footprint_radius_m, allocator, tick_rate_hz, max_attempts, max_rejections.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry
from omnifleet_interfaces.action import Dock, ExecuteTask, FleetMove, Undock
from omnifleet_interfaces.msg import (GoalRejection, RobotModes, TaskQueue as TaskQueueMsg,
                                      TaskState as TaskStateMsg, Waypoint)
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node

from omnifleet_core.fleet.clearance import Clearance, Role, Standing, clearance
from omnifleet_core.fleet.modes import Mode
from omnifleet_core.fleet.parking import Parking
from omnifleet_core.fleet.task_run import (CLEAR_TRIES, RETRY_S, WALLED_IN, Decision, Next,
                                          StrandedPairs, TaskRun, step_ended)
from omnifleet_core.fleet.tasks import (ACTIVE, BaselineAllocator, RobotView, Task, TaskAllocator,
                                        TaskError, TaskQueue, TaskSpec, TaskState, check_task,
                                        pair_site_cells, pair_tasks_to_hold, partner_cell,
                                        travel_remaining)
from omnifleet_core.fleet.zones import body_cells, dock_zone, nearest_reachable_spare, path_cells
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.planning.distance import DistanceCache, load_compiled
from omnifleet_core.validation import guarded, require_parameters
from omnifleet_ros.msg_yaml import goal_fingerprint
from omnifleet_ros.node_runner import run_node
from omnifleet_ros.params import declare_fleet_layout, describe
from omnifleet_ros.pose_inbox import PoseInbox
from omnifleet_ros.pose_stream import fleet_topic
from omnifleet_ros import qos
from omnifleet_ros.qos import ACTION_QOS
from omnifleet_ros.robot_modes import MODES_TOPIC, goal_id_hex, modes_from_msg

Result = ExecuteTask.Result
TASK_ACTION = '/fleet/task'
TASKS_TOPIC = '/fleet/tasks'
HEARD_S = 1.0       # a robot whose pose is older is not given a task
LOST_S = 3.0        # a robot serving a task whose pose is this old is lost (its task is re-queued)
# Feedback keeps EVENT_DEPTH messages (rclpy's default is 10): a burst of tasks accepted in one tick
# sends one feedback each, and a client that subscribes with this depth too gets them all.
FEEDBACK_QOS = qos.profile('task_feedback')
PARAMETER_RANGES = {'tick_rate_hz': (1.0, 50.0, 'Hz'), 'max_attempts': (1, 100, ''),
                    'max_rejections': (1, 10000, '')}
# Rejections of a FleetMove that say the fleet is busy now, not that the goal is wrong: sent again.
BUSY_REASONS = ('the fleet is running a goal', 'busy with another fleet goal', 'is moving for the fleet',
                'is occupied by')


def _point(w: Waypoint) -> tuple:
    return (w.x, w.y, w.theta)


def _between_steps(run: TaskRun | None) -> bool:
    """The task's robots stand between two of its steps: no goal of it in flight or running."""
    return run is not None and not run.sent and run.handle is None and not run.canceling


@dataclass
class _Goal:
    """An accepted ExecuteTask goal. It is executed only when its task has ended: a goal waiting in an
    execute coroutine would keep rclpy's executor from ever sleeping (it yields every unfinished task
    on every turn: 100 queued tasks spun a core), so the goal's status stays ACCEPTED while its task
    is open, and its state is in the feedback."""

    handle: object
    result: object = None            # set when the task has ended
    last_feedback: tuple = ()
    reported: int = 0                # entries of the task's history sent as feedback


class TaskDispatcher(Node):
    def __init__(self):
        super().__init__('task_dispatcher')
        layout = declare_fleet_layout(self)
        self.names, pose_topic = layout.names, layout.pose_topic
        allocator = self.declare_parameter(
            'allocator', 'nearest', describe('nearest (distance, priorities, reservations) or '
                                             'baseline (first idle robot, oldest task)')).value
        rate = self.declare_parameter('tick_rate_hz', 5.0, describe('allocation rate [Hz]')).value
        self.max_attempts = self.declare_parameter(
            'max_attempts', 3, describe('starts of a task before it fails')).value
        self.max_rejections = self.declare_parameter(
            'max_rejections', 20, describe('non-busy rejections of a step before the task is '
                                           're-queued')).value
        require_parameters({'tick_rate_hz': rate, 'max_attempts': self.max_attempts,
                            'max_rejections': self.max_rejections}, PARAMETER_RANGES)
        if allocator not in ('nearest', 'baseline'):
            raise ValueError(f'allocator: unknown {allocator!r}; known: nearest, baseline')
        self.grid = layout.grid
        self.fits = self.grid.inflated(layout.footprint_m)
        self.cache = DistanceCache(self.fits)
        load_compiled()           # the compiled core now, not in the first task's allocation
        self.allocator = (TaskAllocator(self.fits, self.cache) if allocator == 'nearest'
                          else BaselineAllocator())
        self.queue = TaskQueue()
        self._ways: dict[str, set] = {}       # pair task id -> the cells its carry sweeps
        self._held: dict[str, str] = {}       # pair task id -> the pair task it waits for
        self.goals: dict[str, _Goal] = {}
        self.runs: dict[str, TaskRun] = {}
        self.stranded = StrandedPairs()
        self.parking = Parking(DEFAULT_ROBOT.footprint_radius_m)
        self.modes: dict = {}
        self.modes_heard = False
        self.rejection_reasons: dict[str, str] = {}   # FleetMove fingerprint -> reason
        self._version = 0
        self._published = -1
        self._tokens = itertools.count(1)
        self.inboxes = {}
        for name in self.names:
            self.inboxes[name] = PoseInbox()      # the newest pose, taken when read
            self.inboxes[name].follow(qos.polled_subscription(
                self, Odometry, fleet_topic(f'/{name}/{pose_topic}'),
                qos.fleet_key(qos.pose_key(pose_topic)), 'tasks'))
        qos.subscription(self, RobotModes, MODES_TOPIC, 'robot_modes', 'tasks', self._on_modes)
        qos.subscription(self, GoalRejection, '/fleet/move/rejections', 'fleet_rejections', 'client',
                         self._on_move_rejection)
        self.move_client = ActionClient(self, FleetMove, '/fleet/move', **ACTION_QOS)
        self.dock_client = ActionClient(self, Dock, '/fleet/dock', **ACTION_QOS)
        self.undock_client = ActionClient(self, Undock, '/fleet/undock', **ACTION_QOS)
        self.tasks_pub = qos.publisher(self, TaskQueueMsg, TASKS_TOPIC, 'tasks')
        self.reject_pub = qos.publisher(self, GoalRejection, f'{TASK_ACTION}/rejections',
                                        'fleet_rejections')
        self.server = ActionServer(self, ExecuteTask, TASK_ACTION, execute_callback=self._execute,
                                   goal_callback=self._on_goal,
                                   handle_accepted_callback=self._on_accepted,
                                   cancel_callback=lambda _gh: CancelResponse.ACCEPT,
                                   feedback_pub_qos_profile=FEEDBACK_QOS, **ACTION_QOS)
        self.create_timer(1.0 / rate, self._tick)
        self._publish_queue(force=True)
        self.get_logger().info(f'tasks for {len(self.names)} robot(s) on {self.grid.name}, allocator '
                               f'{allocator}, poses from {pose_topic}/fleet')

    # ----- inputs --------------------------------------------------------------------------------
    def _on_modes(self, msg: RobotModes) -> None:
        self.modes = modes_from_msg(msg)
        self.modes_heard = True

    def _on_move_rejection(self, msg: GoalRejection) -> None:
        if len(self.rejection_reasons) > 2000:
            self.rejection_reasons.clear()
        self.rejection_reasons[msg.goal_sha256] = msg.reason

    def _cell_of(self, name: str):
        pose = self.inboxes[name].pose if name in self.inboxes else None
        if pose is None:
            return None
        try:
            return self.grid.world_to_cell(pose.x, pose.y)
        except ValueError:
            return None

    @staticmethod
    def _spec(goal) -> TaskSpec:
        return TaskSpec(_point(goal.pickup), _point(goal.dropoff), goal.priority, goal.earliest_start_s,
                        bool(goal.needs_pair), goal.name)

    def _check(self, goal) -> str | None:
        robots = [c for c in (self._cell_of(n) for n in self.names) if c is not None]
        reason, _, _ = check_task(self._spec(goal), self.fits, self.cache, robots)
        if reason is None and goal.needs_pair and len(self.names) < 2:
            reason = f'needs_pair: the fleet has {len(self.names)} robot; a pair task needs two'
        return reason

    # ----- the action server ---------------------------------------------------------------------
    def _on_goal(self, goal) -> GoalResponse:
        reason = guarded(self._check, goal)
        if reason is None:
            return GoalResponse.ACCEPT
        self.get_logger().warning(f'rejected a task: {reason}')
        self.reject_pub.publish(GoalRejection(goal_sha256=goal_fingerprint(goal),
                                              action_name=TASK_ACTION, reason=reason))
        return GoalResponse.REJECT

    def _on_accepted(self, goal_handle) -> None:
        """Queued in the order accepted (this callback runs in that order)."""
        goal = goal_handle.request
        task_id = goal_id_hex(goal_handle)
        _, pick, drop = check_task(self._spec(goal), self.fits, self.cache)
        self.queue.add(task_id, self._spec(goal), pick, drop, time.monotonic())
        self.goals[task_id] = _Goal(goal_handle)
        self._changed()
        self.get_logger().info(f'task {task_id[:8]}{" " + goal.name if goal.name else ""} queued: '
                               f'{pick} -> {drop}, priority {goal.priority}'
                               + (', needs a pair' if goal.needs_pair else ''))

    def _execute(self, goal_handle):
        """Run once, when the task has ended (see _end): the goal's final status and its result."""
        entry = self.goals.pop(goal_id_hex(goal_handle), None)
        if entry is None or entry.result is None:      # cannot happen: _end sets it first
            goal_handle.abort()
            return Result(error_code=Result.UNKNOWN, state='failed', error_msg='task not ended')
        if entry.result.error_code == Result.NONE:
            goal_handle.succeed()
        elif entry.result.error_code == Result.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return entry.result

    def _changed(self) -> None:
        self._version += 1

    # ----- the tick ------------------------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        self._handle_cancels(now)
        self._handle_lost(now)
        self._allocate(now)
        for task_id in list(self.runs):
            self._drive(task_id, now)
        self._retry_stranded(now)
        self._park(now)
        self._send_feedback()
        self._publish_queue()

    def _idle(self, name: str) -> bool:
        """The fleet holds ``name`` idle, with no other node commanding it (/fleet/robot_modes)."""
        mode = self.modes.get(name)
        return mode is not None and mode.mode is Mode.IDLE and not mode.owner

    def _robot_free(self, name: str, busy: set, now: float) -> bool:
        """Idle for the fleet, holding no task of ours, not waiting to be parked, and heard within
        HEARD_S (the fleet's own verdict on a robot it just released comes a tick later)."""
        return (self._idle(name) and name not in busy and not self.parking.holds(name)
                and now - self.inboxes[name].received_s < HEARD_S and self._cell_of(name) is not None)

    def _busy(self) -> set:
        busy = set(self.queue.busy_robots())
        for run in self.runs.values():
            busy.update(run.evicted)
        return busy

    def _allocate(self, now: float) -> None:
        if not self.modes_heard:
            return
        busy = self._busy()
        views = []
        active = self.queue.busy_robots()
        for name in self.names:
            cell = self._cell_of(name)
            if cell is None:
                continue
            if self._robot_free(name, busy, now):
                views.append(RobotView(name, cell, True))
            elif name in active and not active[name].spec.needs_pair:
                task = active[name]
                views.append(RobotView(name, cell, False, task.dropoff_cell,
                                       travel_remaining(self.cache, self.fits, task, cell)))
        plan = self.allocator.allocate(self.queue, views, now, self._pair_tasks_to_hold(now))
        before = [(t.id, t.state, t.robots) for t in self.queue.waiting()]
        self.queue.reserve(plan.reserve, now)
        for task_id, robots in plan.start.items():
            task = self.queue.assign(task_id, robots, now)
            self.runs[task_id] = TaskRun(self._steps(task))
            self.get_logger().info(f'task {task_id[:8]} assigned to {", ".join(robots)} (attempt '
                                   f'{task.attempts})')
        if before != [(t.id, t.state, t.robots) for t in self.queue.waiting()]:
            self._changed()

    def _pair_tasks_to_hold(self, now: float) -> dict:
        """{waiting pair task: the started pair task whose way it shares} (tasks.pair_tasks_to_hold),
        each new wait logged once."""
        pairs = [t for t in self.queue.open_tasks() if t.spec.needs_pair]
        self._ways = {t.id: self._ways.get(t.id) or self._pair_way(t) for t in pairs}
        waiting = [(t.id, self._ways[t.id]) for t in self.queue.waiting(now)
                   if t.spec.needs_pair and not t.committed]
        started = {t.id: self._ways[t.id] for t in pairs if t.committed or t.state in ACTIVE}
        held = pair_tasks_to_hold(waiting, started)
        for task_id, other in held.items():
            if self._held.get(task_id) != other:
                self.get_logger().info(
                    f'task {task_id[:8]} waits for pair task {other[:8]}: their carries share the '
                    f'way (a docked pair cannot pass another in an aisle)')
        self._held = held
        return held

    def _pair_way(self, task: Task) -> set:
        """The cells a pair task's dock and carry take: its pair sites and its carry's sweep."""
        return self._carry_cells(task) | pair_site_cells(task.pickup_cell, task.spec.pickup[2],
                                                         task.dropoff_cell, task.spec.dropoff[2])

    def _steps(self, task: Task) -> list:
        pick, drop = task.spec.pickup, task.spec.dropoff
        if not task.spec.needs_pair:
            robot = task.robots[0]
            return [('move', {robot: pick}), ('move', {robot: drop})]
        a, b = task.robots
        px, py = self.grid.cell_to_world(partner_cell(task.pickup_cell, pick[2]))
        return [('move', {a: pick, b: (px, py, pick[2])}), ('dock', (a, b)), ('carry', drop),
                ('undock', None)]

    # ----- cancel, loss ------------------------------------------------------------------------
    def _handle_cancels(self, now: float) -> None:
        for task_id, entry in list(self.goals.items()):
            if not entry.handle.is_cancel_requested:
                continue
            task = self.queue.tasks.get(task_id)
            if task is None or not task.open:
                continue
            run = self.runs.get(task_id)
            if run is not None and run.finish_canceled:
                continue
            if run is None or (run.handle is None and not run.sent):
                if run is not None and run.pair:
                    run.undock_then_cancel(now)
                else:
                    self._end(task_id, TaskState.CANCELED, 'canceled by its client', now)
            elif not run.canceling:
                run.canceling = True
                self.get_logger().info(f'task {task_id[:8]}: canceling its running step')
                if run.handle is not None:
                    run.handle.cancel_goal_async()

    def _handle_lost(self, now: float) -> None:
        """A robot the fleet reports unresponsive, or whose pose has been silent for LOST_S, loses its
        task (re-queued)."""
        for name, task in list(self.queue.busy_robots().items()):
            if not task.open or name not in task.robots:
                continue                # re-queued already this tick (its partner was lost)
            mode = self.modes.get(name)
            inbox = self.inboxes.get(name)
            if mode is not None and mode.mode is Mode.UNRESPONSIVE:
                why = f'{name} is unresponsive ({mode.detail or "no pose"})'
            elif inbox is not None and inbox.count and now - inbox.received_s > LOST_S:
                why = f'no pose of {name} for {now - inbox.received_s:.1f} s'
            else:
                continue
            run = self.runs.get(task.id)
            if run is not None and run.handle is not None:
                run.handle.cancel_goal_async()
            self._requeue(task.id, why, now, lost=name)

    def _retry_stranded(self, now: float) -> None:
        """Undock again the pairs tasks left docked, when their back-off has passed."""
        if not self.stranded.pairs or not self.modes_heard or not self.undock_client.server_is_ready():
            return
        coupled = {m.pair for m in self.modes.values() if m.mode is Mode.COUPLED and m.pair}
        for pair in self.stranded.due(now, coupled):
            self._send(self.undock_client, Undock.Goal(coupled_name=pair), 'undock',
                       lambda ok, why, pair=pair: self._stranded_ended(pair, ok, why))

    @staticmethod
    def _send(client, goal, what: str, ended) -> None:
        """Send ``goal`` on ``client``; ``ended(succeeded, why)`` when it is refused, its server
        vanishes or it ends."""
        def answered(future):
            try:
                handle = future.result()
            except Exception as exc:  # the server vanished
                ended(False, f'{what}: {exc}')
                return
            if not handle.accepted:
                ended(False, f'the {what} was refused')
                return
            handle.get_result_async().add_done_callback(finished)

        def finished(future):
            try:
                response = future.result()
                ok = response.status == GoalStatus.STATUS_SUCCEEDED
                why = response.result.error_msg or f'status {response.status}'
            except Exception as exc:  # the server vanished mid-goal
                ok, why = False, f'{what}: {exc}'
            ended(ok, why)

        client.send_goal_async(goal).add_done_callback(answered)

    def _stranded_ended(self, pair: str, ok: bool, why: str) -> None:
        members = self.stranded.members(pair)
        line = self.stranded.ended(pair, ok, why, time.monotonic())
        self._log(line, ok)
        if ok:
            self.parking.add(reversed(members), time.monotonic())

    # ----- parking robots an undock left off their cells' centres -------------------------------
    def _park(self, now: float) -> None:
        for line in self.parking.expired(now):
            self.get_logger().warning(line)
        if not self.parking.waiting or not self.move_client.server_is_ready():
            return
        poses = {n: self.inboxes[n].pose for n in self.names if self.inboxes[n].pose is not None}
        busy = self._busy()
        chosen = self.parking.next(
            now, {n: (p.x, p.y) for n, p in poses.items()},
            lambda xy: self.grid.cell_to_world(self.grid.world_to_cell(*xy)),
            lambda n: self._idle(n) and n not in busy)
        if chosen is None:
            return
        name, (x, y) = chosen
        goal = FleetMove.Goal(robots=[name], goals=[Waypoint(x=float(x), y=float(y),
                                                             theta=float(poses[name].theta))])
        self.get_logger().info(f'{name} is sent to its cell\'s centre ({x:.2f}, {y:.2f})')
        self._send(self.move_client, goal, 'park move',
                   lambda ok, why: self._log(self.parking.ended(name, ok, why, time.monotonic()), ok))

    def _log(self, line: str, ok: bool) -> None:
        """``line`` (if any) as info if ``ok``, else as a warning (rclpy refuses one call site
        logging at two severities)."""
        if line and ok:
            self.get_logger().info(line)
        elif line:
            self.get_logger().warning(line)

    def _requeue(self, task_id: str, reason: str, now: float, lost: str = '') -> None:
        run = self.runs.pop(task_id, None)
        task = self.queue.get(task_id)
        if run is not None and run.pair and not lost:
            reason += f' (the pair {run.pair} stays docked)'
            self.stranded.add(run.pair, reason, now, task.robots)
        if task.attempts >= self.max_attempts:
            self._end(task_id, TaskState.FAILED, f'{reason}; gave up after {task.attempts} '
                                                 f'attempt(s)', now)
            return
        if lost:
            self.queue.robot_lost(lost, reason, now)
        else:
            self.queue.requeue(task_id, reason, now)
        self.get_logger().warning(f'task {task_id[:8]} re-queued: {reason}')
        self._changed()

    # ----- executing a task ------------------------------------------------------------------------
    def _drive(self, task_id: str, now: float) -> None:
        run = self.runs.get(task_id)
        task = self.queue.tasks.get(task_id)
        if run is None or task is None or not task.open:
            return
        if run.sent or run.handle is not None or run.canceling or now < run.retry_at:
            return
        if run.index >= len(run.steps):
            return
        if any(set(task.robots) & set(other.evicted) for other in self.runs.values() if other is not run):
            return          # moved aside for another task's step: its own step waits for that move
        if run.refused:     # the last send was refused: its reason has come by now (or never will)
            reason = self.rejection_reasons.get(run.refused, '')
            run.refused = ''
            if reason:
                run.last_reason = reason
                if not any(b in reason for b in BUSY_REASONS):
                    run.rejections += 1
                    if run.rejections >= self.max_rejections:
                        self._requeue(task_id, f'its {run.steps[run.index][0]} was rejected '
                                               f'{run.rejections} times: {reason}', now)
                        return
        kind, payload = run.steps[run.index]
        if run.clear_failures >= CLEAR_TRIES:
            room = Clearance()  # they cannot get out of the way: the step goes (and fails) without
        elif kind in ('carry', 'dock', 'undock'):
            room = self._in_the_way(task, kind)
        elif kind == 'move' and WALLED_IN in run.last_reason:
            room = self._in_the_way(task, kind, payload)
        else:
            room = Clearance()
        along = {name: self._where(name) for name in room.along}
        if room.aside:          # robots standing on the way: moved aside first, in a move of their own
            kind, payload = 'clear', {**room.aside, **along}
        run.token = next(self._tokens)      # unique across runs: a re-queued task's old goal is stale
        token = run.token
        run.sent = True
        if kind in ('move', 'carry', 'clear'):
            robots = dict(payload) if kind != 'carry' else {run.pair: payload}
            if kind == 'clear':
                run.evicted = tuple(robots)
            else:
                robots.update(along)        # a move's own walls come along (clearance, joint)
                run.evicted = tuple(along) + tuple(self._make_room(task, robots))
            goal = FleetMove.Goal(robots=list(robots),
                                  goals=[Waypoint(x=float(x), y=float(y), theta=float(t))
                                         for x, y, t in robots.values()])
            client = self.move_client
        elif kind == 'dock':
            goal = Dock.Goal(robot_a=payload[0], robot_b=payload[1], mode=Dock.Goal.MODE_LATERAL)
            client = self.dock_client
        else:
            goal = Undock.Goal(coupled_name=run.pair)
            client = self.undock_client
        if not client.server_is_ready():
            run.sent = False
            run.retry_at = now + 0.5
            run.last_reason = f'{kind}: the server is not available'
            return
        future = client.send_goal_async(goal)
        future.add_done_callback(lambda f: self._on_answer(task_id, token, kind, goal, f))

    def _make_room(self, task: Task, robots: dict) -> list[str]:
        """Idle robots without a task standing on a goal cell of ``robots`` are added to the move,
        each to the nearest cell no robot stands on and no open task uses; returns them."""
        targets = {self.grid.world_to_cell(x, y) for x, y, _ in robots.values()}
        busy = self._busy()
        standing = {n: self._cell_of(n) for n in self.names}
        used = set(targets) | {c for c in standing.values() if c is not None} | self._task_cells()
        out = []
        for name, cell in standing.items():
            if cell not in targets or name in robots or name in busy or not self._idle(name):
                continue
            spot = self._nearest_spare(name, cell, used)
            if spot is None:
                continue
            used.add(spot)
            x, y = self.grid.cell_to_world(spot)
            robots[name] = (x, y, 0.0)
            out.append(name)
            self.get_logger().info(f'task {task.id[:8]}: {name} makes room at {spot}')
        return out

    def _task_cells(self) -> set:
        """Cells the open tasks use, where no robot is parked: pick-ups, drop-offs, pair sites."""
        used = set()
        for t in self.queue.open_tasks():
            used.update((t.pickup_cell, t.dropoff_cell))
            if t.spec.needs_pair:
                used |= pair_site_cells(t.pickup_cell, t.spec.pickup[2], t.dropoff_cell,
                                        t.spec.dropoff[2])
        return used

    def _body(self, name: str) -> list:
        pose = self.inboxes[name].pose if name in self.inboxes else None
        return [] if pose is None else body_cells(self.grid, pose.x, pose.y,
                                                  DEFAULT_ROBOT.footprint_radius_m)

    def _in_the_way(self, task: Task, kind: str = 'carry', moves: dict | None = None) -> Clearance:
        """The robots standing where a task's next step needs room that move for it
        (omnifleet_core.fleet.clearance: idle robots without a task, or held up between the steps of
        a single-robot task (_held_up), go aside to a spare point; robots between their own task's
        steps come along, each to where it stands). A dock or an undock needs the cells robot_b
        sweeps between the two robots (the fleet planner refuses the step while any robot stands
        there). A carry: a shortest path of cells from the pick-up to the drop-off, each with its
        neighbours along the pair's long axis (the fleet plans a pair around the other robots'
        cells, and a pair, three cells long, cannot pass a robot in a one-cell aisle). A move
        (``moves``: {robot: (x, y, theta)}) the fleet found no path for around the robots standing
        outside the plan: a shortest path of cells on the map from each robot to its goal."""
        if kind == 'move':
            swept = set()
            for name, (x, y, _t) in (moves or {}).items():
                start = self._cell_of(name)
                if start is not None:
                    swept |= path_cells(self.fits, self.cache, start, self.grid.world_to_cell(x, y))
        elif kind in ('dock', 'undock'):
            a, b = (self.inboxes[n].pose if n in self.inboxes else None for n in task.robots[:2])
            if a is None or b is None:
                return Clearance()
            swept = set(dock_zone(self.grid, (a.x, a.y), (b.x, b.y),
                                  DEFAULT_ROBOT.footprint_radius_m, undock=kind == 'undock'))
        else:
            swept = self._carry_cells(task)
        standing = self._standing()
        used = swept | {r.cell for r in standing.values()} | self._task_cells()
        if task.spec.needs_pair and kind in ('move', 'dock'):
            used |= self._carry_cells(task)     # nobody is sent aside onto the pair's way ahead
        room = clearance(self.fits, swept, standing, used, exclude=set(task.robots) | set(moves or {}),
                         joint=kind == 'move')
        for name, spot in room.aside.items():
            self.get_logger().info(f'task {task.id[:8]}: {name} moves aside to {spot} for its {kind}')
            x, y = self.grid.cell_to_world(spot)
            room.aside[name] = (x, y, 0.0)
        if room.along:
            self.get_logger().info(f'task {task.id[:8]}: {", ".join(room.along)} come(s) along '
                                   f'(to where they stand) for its {kind}')
        return room

    def _standing(self) -> dict:
        """{robot: clearance.Standing} for every robot with a pose: its cell, its body's cells and
        whether it may be sent aside, may come along, or is fixed (see clearance.Role)."""
        evicted = {n for run in self.runs.values() for n in run.evicted}
        active = self.queue.busy_robots()
        out = {}
        for name in self.names:
            cell = self._cell_of(name)
            if cell is None:
                continue
            task = active.get(name)
            run = self.runs.get(task.id) if task is not None else None
            if not self._idle(name) or name in evicted or self.parking.holds(name):
                role = Role.FIXED
            elif task is None or self._held_up(name):
                role = Role.ASIDE
            elif _between_steps(run):
                role = Role.ALONG
            else:
                role = Role.FIXED
            out[name] = Standing(cell, frozenset(self._body(name)), role)
        return out

    def _where(self, name: str) -> tuple:
        """(x, y, theta) where ``name`` stands (its latest pose)."""
        pose = self.inboxes[name].pose
        return (pose.x, pose.y, pose.theta)

    def _held_up(self, name: str) -> bool:
        """``name`` serves a single-robot task that stands between its steps, its last move failed
        for now (blocked): it may be moved aside for another task's step like an idle robot (two
        such tasks otherwise wait on each other for ever: in a 20-robot shift a loaded robot stood
        in the way of a pair's dock while the staged pair walled in its way to the drop-off)."""
        task = self.queue.busy_robots().get(name)
        run = self.runs.get(task.id) if task is not None else None
        return _between_steps(run) and not task.spec.needs_pair and run.transient > 0

    def _carry_cells(self, task: Task) -> set:
        """The cells a pair task's carry sweeps (see _in_the_way)."""
        step = partner_cell((0, 0), task.spec.pickup[2])
        return path_cells(self.fits, self.cache, task.pickup_cell, task.dropoff_cell,
                          (step[0] // 2, step[1] // 2))

    def _nearest_spare(self, name: str, cell, used):
        """The nearest cell not in ``used`` that ``name``, standing in ``cell``, can reach around the
        bodies of the other robots (zones.nearest_reachable_spare), or None."""
        walls = {c for other in self.names if other != name for c in self._body(other)}
        return nearest_reachable_spare(self.fits, cell, used, walls - {cell})

    def _on_answer(self, task_id: str, token: int, kind: str, goal, future) -> None:
        run = self.runs.get(task_id)
        if run is None or run.token != token:
            handle = future.result() if future.exception() is None else None
            if handle is not None and handle.accepted:       # a stale step: stop it
                handle.cancel_goal_async()
            return
        run.sent = False
        now = time.monotonic()
        handle = future.result() if future.exception() is None else None
        if handle is None or not handle.accepted:
            run.evicted = ()
            if run.canceling:
                self._end(task_id, TaskState.CANCELED, 'canceled by its client', now)
                return
            if kind in ('move', 'carry', 'clear'):
                run.refused = goal_fingerprint(goal)   # its reason is judged before the next send
            else:
                run.rejections += 1
                run.last_reason = f'{kind} goal rejected'
                if run.rejections >= self.max_rejections:
                    self._requeue(task_id, f'its {kind} was rejected {run.rejections} times', now)
                    return
            run.retry_at = now + RETRY_S
            return
        run.handle = handle
        run.rejections = 0
        task = self.queue.get(task_id)
        if run.canceling:
            handle.cancel_goal_async()
        elif task.state is TaskState.ASSIGNED:
            self.queue.start(task_id, now)
            self._changed()
        elif task.state is TaskState.LOADED and kind in ('move', 'carry'):
            self.queue.advance(task_id, TaskState.TO_DROPOFF, now)
            self._changed()
        handle.get_result_async().add_done_callback(
            lambda f: self._on_result(task_id, token, kind, f))

    def _on_result(self, task_id: str, token: int, kind: str, future) -> None:
        run = self.runs.get(task_id)
        if run is None or run.token != token:
            return
        now = time.monotonic()
        task = self.queue.tasks.get(task_id)
        if task is None or not task.open:
            run.handle, run.evicted = None, ()
            return
        try:
            response = future.result()
            status, result = response.status, response.result
        except Exception as exc:  # the server vanished mid-goal
            status, result = GoalStatus.STATUS_UNKNOWN, None
            run.last_reason = f'{kind}: {exc}'
        succeeded = status == GoalStatus.STATUS_SUCCEEDED
        why = (result.error_msg if result is not None and result.error_msg
               else run.last_reason or f'status {status}')
        lost = '' if succeeded else self._lost_robot(task, result)
        coupled = result.coupled_name if succeeded and kind == 'dock' else ''
        if succeeded and kind == 'undock':      # robot_b first: it separated outward
            self.parking.add(reversed(task.robots[:2]), now)
        self._act(task_id, task, kind, step_ended(run, kind, succeeded, why, now,
                                                  self.max_rejections, lost, coupled), now)

    def _act(self, task_id: str, task: Task, kind: str, decision: Decision, now: float) -> None:
        """Carry out what the end of a step decided (omnifleet_core.fleet.task_run.step_ended)."""
        run = self.runs[task_id]
        if decision.next is Next.WAIT:
            if decision.reason:
                self.get_logger().info(f'task {task_id[:8]}: {decision.reason}')
        elif decision.next is Next.DRIVE:
            self._drive(task_id, now)
        elif decision.next is Next.REQUEUE:
            self._requeue(task_id, decision.reason, now, lost=decision.lost)
        elif decision.next is Next.CANCELED:
            self._end(task_id, TaskState.CANCELED, decision.reason, now)
        elif decision.next is Next.DELIVERED:
            self.get_logger().warning(f'task {task_id[:8]}: {decision.reason}')
            self.stranded.add(run.pair, decision.reason, now, task.robots)
            self._end(task_id, TaskState.DELIVERED, decision.reason, now)
        else:                               # ADVANCED: on to the next step
            if task.state is TaskState.TO_PICKUP and (kind == 'dock' or not task.spec.needs_pair):
                self.queue.advance(task_id, TaskState.LOADED, now, 'at the pick-up')
                self._changed()
            if run.index >= len(run.steps):
                self._end(task_id, TaskState.DELIVERED, 'delivered', now)
                return
            self._drive(task_id, now)

    def _lost_robot(self, task: Task, result) -> str:
        """The robot of ``task`` the fleet reports unresponsive (from the modes or the outcomes)."""
        for name in task.robots:
            mode = self.modes.get(name)
            if mode is not None and mode.mode is Mode.UNRESPONSIVE:
                return name
        for outcome in getattr(result, 'outcomes', []) or []:
            if outcome.name in task.robots and outcome.error_code == FleetMove.Result.ROBOT_UNRESPONSIVE:
                return outcome.name
        return ''

    def _end(self, task_id: str, state: TaskState, reason: str, now: float) -> None:
        task = self.queue.get(task_id)
        try:
            if state is TaskState.DELIVERED:
                self.queue.advance(task_id, TaskState.DELIVERED, now, reason)
            elif state is TaskState.CANCELED:
                self.queue.cancel(task_id, now, reason)
            else:
                self.queue.fail(task_id, reason, now)
        except TaskError as exc:
            self.get_logger().error(f'task {task_id[:8]}: {exc}')
            return
        self.runs.pop(task_id, None)
        self._changed()
        entry = self.goals.get(task_id)
        code = {TaskState.DELIVERED: Result.NONE, TaskState.CANCELED: Result.CANCELED,
                TaskState.FAILED: Result.FAILED}[state]

        def after(t):
            return t - task.accepted_s if t >= 0 else -1.0

        result = Result(error_code=code, state=state.value,
                        error_msg='' if state is TaskState.DELIVERED else reason,
                        robots=list(task.robots), assigned_after_s=after(task.assigned_s),
                        loaded_after_s=after(task.loaded_s), ended_after_s=after(task.ended_s),
                        attempts=task.attempts)
        self.get_logger().info(f'task {task_id[:8]} {state.value}'
                               + (f' by {", ".join(task.robots)}' if task.robots else '')
                               + (f': {reason}' if state is not TaskState.DELIVERED else '')
                               + f' after {after(task.ended_s):.1f} s')
        if entry is None:
            return
        entry.result = result
        entry.handle.execute()       # runs _execute at once: the final status and the result

    # ----- outputs ---------------------------------------------------------------------------------
    def _send_feedback(self) -> None:
        """Every state a task went through since the last tick, in order (none is skipped, even one
        that lasted less than a tick), and a queued task's new queue position."""
        order = {t.id: i for i, t in enumerate(t for t in self.queue.waiting() if not t.committed)}
        for task_id, entry in self.goals.items():
            task = self.queue.tasks.get(task_id)
            if task is None or not task.open:
                continue
            position = order.get(task_id, 0) if task.state is TaskState.QUEUED else 0
            run = self.runs.get(task_id)
            waiting = (f'waiting: {run.last_reason}' if run is not None and run.last_reason
                       and run.handle is None else '')
            new = task.history[entry.reported:]
            entry.reported = len(task.history)
            for i, (_, state, robots, detail) in enumerate(new):
                self._feedback(entry, state, robots, position,
                               waiting if i == len(new) - 1 and waiting else detail)
            now_key = (task.state, task.robots, position, waiting or task.detail)
            if not new and entry.last_feedback != now_key:
                self._feedback(entry, *now_key)

    @staticmethod
    def _feedback(entry: _Goal, state: TaskState, robots, position: int, detail: str) -> None:
        entry.last_feedback = (state, tuple(robots), position, detail)
        entry.handle.publish_feedback(ExecuteTask.Feedback(
            state=state.value, robots=list(robots), queue_position=position, detail=detail))

    def _task_msg(self, task: Task, now: float) -> TaskStateMsg:
        s = task.spec
        return TaskStateMsg(id=task.id, name=s.name, state=task.state.value, robots=list(task.robots),
                            pickup=Waypoint(x=float(s.pickup[0]), y=float(s.pickup[1]),
                                            theta=float(s.pickup[2])),
                            dropoff=Waypoint(x=float(s.dropoff[0]), y=float(s.dropoff[1]),
                                             theta=float(s.dropoff[2])),
                            priority=int(s.priority), earliest_start_s=float(s.earliest_start_s),
                            needs_pair=bool(s.needs_pair), attempts=task.attempts,
                            detail=task.detail, age_s=now - task.accepted_s)

    def _publish_queue(self, force: bool = False) -> None:
        if self._version == self._published and not force:
            return
        self._published = self._version
        now = time.monotonic()
        q = self.queue
        msg = TaskQueueMsg(stamp=self.get_clock().now().to_msg(),
                           tasks=[self._task_msg(t, now) for t in q.open_tasks() + q.finished()],
                           delivered=q.counts[TaskState.DELIVERED], failed=q.counts[TaskState.FAILED],
                           canceled=q.counts[TaskState.CANCELED])
        self.tasks_pub.publish(msg)

    def shutdown_hook(self) -> None:
        for run in self.runs.values():
            if run.handle is not None:
                run.handle.cancel_goal_async()


def main(argv=None) -> int:
    return run_node(TaskDispatcher, argv, keep_going=True, events=True)


if __name__ == '__main__':
    raise SystemExit(main())
