"""One fleet mission: plan all agents together, then execute the plan robustly (pure, no ROS).

:class:`FleetExecution` is a state machine the fleet planner node drives with what it hears (poses,
navigate goal answers and results, liveness verdicts) and asks each tick which navigate goals to send
(:meth:`FleetExecution.step`). Execution follows the action dependency graph (:mod:`.adg`): each agent
is sent the sub-path up to its next unmet dependency as one navigate goal of timed waypoints; when
dependencies are met the goal is extended by sending a newer goal (which preempts the running one).

Robustness:
* delays never cause collisions or deadlocks (ADG order, see :mod:`.adg`);
* an unresponsive agent is held in place by the graph (nobody enters the cells it occupies or is
  moving into); once every other agent is done or waiting, the waiting ones are re-planned around it
  (its cell and every cell of the sub-path it was sent blocked: it may be driving it, unheard); if
  it comes back, it is re-planned into the mission at the next quiet moment;
* a mission whose other agents are done ends ``rejoin_wait_s`` later if the lost agent stays away;
* a navigate goal not answered (accepted or rejected) within ``answer_timeout_s`` is sent again (the
  earlier one's late answer is ignored: only the newest goal of an agent counts); an unanswered goal
  alone never makes an agent unresponsive (:mod:`.liveness`: that takes a silent pose stream);
* every goal has a time limit, ``mission_time_factor`` x its planned duration +
  ``mission_time_margin_s``, from when it was planned: past it, each of its agents not arrived fails
  with why it is not there (waiting for whom, its goal unanswered, ...) and a moving one is parked
  in one of the two cells the graph holds for it; an unresponsive one keeps its verdict (it stops at
  the end of the cells it was sent). So no goal runs for ever, whatever the link does.

Frames and units: poses in the map frame [m, rad]; cells ``(col, row)`` of the planning grid; times
[s] on one monotonic clock given by the caller.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from typing import Callable, Sequence

from omnifleet_core.geometry import Pose2D
from omnifleet_core.planning import Grid, PlanningError
from omnifleet_core.planning.distance import DistanceCache
from omnifleet_core.planning.errors import Problem
from omnifleet_core.robot import DEFAULT_ROBOT

from .adg import AdgState, Cell, DependencyGraph
from .merge import MergeError, merge_plan
from .pairs import covered
from .zones import disc_cells

Planner = Callable[[list[Cell], list[Cell], set[Cell]], list[list[Cell]]]
"""``planner(starts, goals, blocked_cells) -> paths``: plans agents on the fleet's grid with extra
blocked cells; raises PlanningError for a bad request, RuntimeError when no plan was found."""


class AgentState(str, Enum):
    """An agent's state in a mission (the strings of omnifleet_interfaces/msg/RobotProgress)."""

    PLANNING = 'planning'
    WAITING = 'waiting'          # held: its next cell is not yet released by the agents planned before it
    MOVING = 'moving'
    ARRIVED = 'arrived'
    UNRESPONSIVE = 'unresponsive'
    FAILED = 'failed'


class MissionError(IntEnum):
    """Result codes (the same values as omnifleet_interfaces/action/FleetMove.Result)."""

    NONE = 0
    UNKNOWN = 1
    INVALID_GOAL = 2
    PLANNING_FAILED = 3
    ROBOT_UNRESPONSIVE = 4
    ROBOT_FAILED = 5
    CANCELED = 6


@dataclass(frozen=True)
class ExecutionParams:
    """Tuning of the execution.

    Attributes:
        step_duration_s: time planned per grid timestep [s] (a cell move at cruise speed plus slack).
        follow_plan_timing: send each waypoint's planned arrival time as its earliest arrival, so a
            robot does not run ahead of the plan (the ADG keeps it safe either way).
        arrive_radius_m: an action is complete when the robot's centre is this close to the centre of
            the cell it moves into [m] (it has then left the cell it came from by 0.5 m - this).
        centre_tolerance_m: a robot further than this from its start cell's centre is first sent to
            the centre [m].
        footprint_radius_m: the robots' footprint radius [m]: a re-plan keeps off every cell an
            unresponsive or failed robot's footprint reaches into where it was last seen.
        rejoin_wait_s: how long a mission whose other agents are done waits for a lost agent [s].
        max_goal_retries: navigate goals that fail (not preempted) are re-sent this often.
        answer_timeout_s: a navigate goal not answered within this is sent again [s]. Over one
            matched pair of endpoints a lost request or answer is repaired at a later heartbeat
            (Fast DDS: every 3 s) and the answers come in order, so sending again does not make
            them come sooner; it is for a request that no server will answer (sent to a server
            that was restarted before its reader matched).
        mission_time_factor, mission_time_margin_s: a goal's time limit is its planned duration
            times the factor plus the margin [s] (so at least the margin).
    """

    step_duration_s: float = 2.5
    follow_plan_timing: bool = True
    arrive_radius_m: float = 0.12
    centre_tolerance_m: float = 0.03
    footprint_radius_m: float = DEFAULT_ROBOT.footprint_radius_m
    rejoin_wait_s: float = 3.0
    max_goal_retries: int = 2
    answer_timeout_s: float = 10.0
    mission_time_factor: float = 3.0
    mission_time_margin_s: float = 30.0

    def __post_init__(self) -> None:
        for name in ('step_duration_s', 'arrive_radius_m', 'centre_tolerance_m', 'answer_timeout_s',
                     'footprint_radius_m'):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f'{name}: must be a finite number > 0, got {v}')
        if not (self.rejoin_wait_s >= 0):
            raise ValueError(f'rejoin_wait_s: must be >= 0 s, got {self.rejoin_wait_s}')
        if not (1.0 <= self.mission_time_factor and math.isfinite(self.mission_time_factor)):
            raise ValueError(f'mission_time_factor: must be a finite number >= 1, got '
                             f'{self.mission_time_factor}')
        if not (0.0 <= self.mission_time_margin_s and math.isfinite(self.mission_time_margin_s)):
            raise ValueError(f'mission_time_margin_s: must be a finite number >= 0 s, got '
                             f'{self.mission_time_margin_s}')


@dataclass(frozen=True)
class GoalCommand:
    """A navigate goal to send to an agent (it preempts the agent's running goal).

    ``waypoints`` are (x [m], y [m], theta [rad]) in the map frame; ``earliest_arrival_s`` one per
    waypoint relative to the goal's sending (or empty); ``through`` is the number of the agent's plan
    actions complete once the goal succeeds; ``final`` is True when it ends at the agent's goal;
    ``resent_after_s`` > 0: it is sent again because the agent's goal sent that long ago [s] got no
    answer within ``answer_timeout_s``.
    """

    agent: int
    seq: int
    waypoints: list[tuple[float, float, float]]
    earliest_arrival_s: list[float]
    through: int
    final: bool
    resent_after_s: float = 0.0


@dataclass
class AgentOutcome:
    name: str
    error_code: MissionError
    error_msg: str
    pose: Pose2D | None


@dataclass
class _Agent:
    name: str
    goal_pose: Pose2D
    pose: Pose2D | None = None
    heading_rad: float = 0.0
    arrived: bool = False
    failed_reason: str = ''
    lost_reason: str = ''
    lost_since_s: float = math.nan
    rejoin_pending: bool = False
    held_reason: str = ''         # could not be re-planned while others are unresponsive: waits
    lost_replans: int = 0         # the mission's re-plan count when it was lost
    dispatched: int = -1          # `through` of the last goal sent in this plan; -1: none yet
    seq: int = 0                  # sequence number of the last goal sent
    seq_through: dict = field(default_factory=dict)
    seq_final: dict = field(default_factory=dict)
    goal_running: bool = False    # a goal was sent and has not ended
    retries: int = 0
    awaiting_pose: bool = False   # its goal failed for want of a pose: re-sent once one arrives
    recovering: bool = False      # lost, but heard again (its verdict may clear soon)
    tag: str = ''                 # the goal it serves (several goals share one execution)
    sent_through: int = 0         # the most actions ever sent in this plan (released to it)
    canceled: bool = False        # its goal was canceled: it parks where it may (merge)
    resend: bool = False          # replace its running goal now (a merge cut it short; unanswered)
    answered: bool = True         # its newest goal was answered (accepted or rejected)
    sent_s: float = math.nan      # when its newest goal was sent
    unanswered_since_s: float = math.nan   # the first send of the goals still unanswered
    unanswered_sends: int = 0     # goals sent since the last answer
    retired: bool = False         # handed to another commander (see FleetExecution.retire)
    centring: Cell | None = None  # its running goal first takes it back to this cell's centre

    @property
    def lost(self) -> bool:
        return bool(self.lost_reason)

    @property
    def settled(self) -> bool:
        """Nothing more will happen to it without outside help."""
        return self.arrived or bool(self.failed_reason) or self.lost or bool(self.held_reason)


class FleetExecution:
    """Plan and execute one mission of ``names`` to ``goals`` (poses, map frame) on ``grid``.

    Usage (the node's loop): ``plan(now)``; then on every tick ``for cmd in step(now): send(cmd)``;
    feed ``on_pose``, ``on_goal_answer``, ``on_goal_result``, ``set_unresponsive``; stop when
    ``finished``; read ``outcomes()`` and ``error()``.
    """

    def __init__(self, grid: Grid, names: Sequence[str], goals: Sequence[Pose2D],
                 poses: Sequence[Pose2D], planner: Planner, params: ExecutionParams = ExecutionParams(),
                 static_blocked: Sequence[Cell] = (), tag: str = ''):
        if not (len(names) == len(goals) == len(poses)) or not names:
            raise ValueError(f'names, goals, poses: need one of each per agent, got {len(names)}, '
                             f'{len(goals)}, {len(poses)}')
        self.grid = grid
        self.params = params
        self.planner = planner
        self.static_blocked = set(static_blocked)
        self.agents = [_Agent(n, g, p, heading_rad=p.theta, tag=tag)
                       for n, g, p in zip(names, goals, poses)]
        self.graph: DependencyGraph | None = None
        self.state: AdgState | None = None
        self.paths: list[list[Cell]] = []
        self.plan_t0_s = 0.0
        self.replans = 0
        self.finished = False
        self.canceled = False
        self.planning_error = ''
        self._settled_since_s: float | None = None
        self._tag_since: dict[str, float] = {}
        self._limits: dict[str, tuple[float, str]] = {}   # goal tag -> (deadline [s], its limit)
        self.expired: dict[str, str] = {}   # goal tag -> its time limit, once passed
        self._index: dict[str, int] = {}
        self._index_key = (0, 0)
        self._retired = 0
        self.preempted: dict[str, list[tuple[str, str]]] = {}   # old tag -> [(name, newer tag)]

    # ----- planning ------------------------------------------------------------------------------
    def goal_cell(self, i: int) -> Cell:
        g = self.agents[i].goal_pose
        return self.grid.world_to_cell(g.x, g.y)

    def plan(self, now_s: float) -> str:
        """Plan every agent from the cell it is in; returns '' or why planning failed (then finished)."""
        starts = [self.grid.world_to_cell(a.pose.x, a.pose.y) for a in self.agents]
        goals = [self.goal_cell(i) for i in range(len(self.agents))]
        try:
            paths = self._call_planner(range(len(self.agents)), starts, goals, set(self.static_blocked))
        except PlanningError as exc:
            who = f'{self.agents[exc.robot].name}: ' if exc.robot is not None else ''
            self.planning_error = f'{who}{exc.problem.value}: {exc.detail}'
            i = exc.robot
            if (exc.problem is Problem.GOAL_UNREACHABLE and i is not None and self.static_blocked
                    and DistanceCache(self.grid).to(goals[i])[self.grid.index(starts[i])] >= 0):
                # Walled off by robots standing outside the plan, not by the map: for now.
                self.planning_error = (f'{who}no path to its goal {goals[i]} around the robots '
                                       f'standing outside the plan (the map has one)')
        except RuntimeError as exc:
            self.planning_error = str(exc)
        if self.planning_error:
            self.finished = True
            return self.planning_error
        self._install(paths, now_s)
        self._set_limit(self.agents[0].tag, now_s)
        return ''

    def _call_planner(self, indices, starts, goals, blocked) -> list[list[Cell]]:
        # A planner that plans agents differently (e.g. coupled pairs, fleet/pairs.py) learns
        # which agents it is given.
        bind = getattr(self.planner, 'bind_agents', None)
        if bind is not None:
            bind([self.agents[i].name for i in indices])
        return self.planner(starts, goals, blocked)

    def covers(self, added: Sequence['_Agent'] = ()) -> list | None:
        """Per agent (then per ``added`` one) the cell offsets it covers (a coupled pair: the
        planner's ``pairs``, fleet/pairs.py FootprintPlanner; a retired agent: none), or None when
        every agent covers its cell only."""
        pairs = getattr(self.planner, 'pairs', None) or {}
        out = [frozenset() if a.retired else pairs[a.name].offsets if a.name in pairs else None
               for a in list(self.agents) + list(added)]
        return out if any(o is not None for o in out) else None

    def _covered(self, i: int, cell: Cell, covers) -> list[Cell]:
        offsets = covers[i] if covers is not None else None
        return [cell] if offsets is None else covered(cell, offsets)

    def _set_graph(self, completed: Sequence[int] | None = None) -> None:
        """The dependency graph of ``paths`` on the agents' footprints, with ``completed`` actions."""
        self.graph = DependencyGraph.from_paths(self.paths, self.covers())
        self.state = AdgState(self.graph)
        if completed is not None:
            self.state.completed = list(completed)

    def _install(self, paths: list[list[Cell]], now_s: float) -> None:
        self.paths = [list(p) for p in paths]
        self._set_graph()
        self.plan_t0_s = now_s
        for a in self.agents:
            a.dispatched = -1
            a.sent_through = 0
            a.centring = None
            # Action indices are per plan: what a goal sent under the old one covered means nothing
            # now (its result still ends the goal; the poses complete the new plan's actions).
            a.seq_through.clear()
            a.seq_final.clear()
            if a.pose is not None:
                a.heading_rad = a.pose.theta

    def index(self, name: str) -> int | None:
        """The agent index of ``name`` (agents are only ever appended), or None."""
        if self._index_key != (len(self.agents), self._retired):
            self._index = {a.name: i for i, a in enumerate(self.agents) if not a.retired}
            self._index_key = (len(self.agents), self._retired)
        return self._index.get(name)

    def retire(self, name: str) -> bool:
        """Agent ``name``, arrived or failed, leaves the plan for another commander (its robot is
        latched into a pair, or it is a pair that undocked: its pose stream has ended, so it may
        be unresponsive by now): from now on it covers no cell, the plan forgets it (``index`` no
        longer finds it), and a later goal for the name adds it afresh from its pose. Returns
        False, changing nothing, if it is in the plan and not done (moving, held, lost on its way,
        or with a goal running)."""
        i = self.index(name)
        if i is None:
            return True
        a = self.agents[i]
        if not (a.arrived or a.failed_reason) or a.goal_running:
            return False
        a.retired = True
        self._retired += 1
        self._set_graph(self.state.completed)
        return True

    def merge(self, names: Sequence[str], goals: Sequence[Pose2D], poses: Sequence[Pose2D],
              now_s: float, tag: str = '', time_limit_s: float = 2.0,
              static_blocked: Sequence[Cell] | None = None) -> str:
        """Add a goal while the plan runs (:mod:`.merge`): agents not in the plan are added from
        their poses; agents in it are re-planned from their released cells and leave their earlier
        goal (``preempted[old tag]``). Nobody else is stopped or re-planned. Returns '' or why the
        goal could not be merged (then nothing changed)."""
        if self.state is None or self.finished:
            raise ValueError('merge: the execution is not running; plan a new one')
        regoal: dict[int, Cell] = {}
        regoal_pose: dict[int, Pose2D] = {}
        new: list[tuple[Cell, Cell]] = []
        added: list[_Agent] = []
        try:
            for n, g, p in zip(names, goals, poses):
                cell = self.grid.world_to_cell(g.x, g.y)
                i = self.index(n)
                if i is None:
                    new.append((self.grid.world_to_cell(p.x, p.y), cell))
                    added.append(_Agent(n, g, p, heading_rad=p.theta, tag=tag))
                else:
                    if self.agents[i].lost or self.agents[i].rejoin_pending:
                        return f'{n}: unresponsive; it cannot be given a new goal now'
                    regoal[i] = cell
                    regoal_pose[i] = g
        except ValueError as exc:
            return str(exc)
        if static_blocked is not None:
            self.static_blocked = set(static_blocked)
        error = self._merge(regoal, regoal_pose, new, added, now_s, tag, time_limit_s)
        if not error:
            self._set_limit(tag, now_s)
        return error

    def _set_limit(self, tag: str, now_s: float) -> None:
        """Goal ``tag``'s time limit: from now, its planned duration is the plan's steps from its
        earliest action not yet complete (any agent's: the robots may run behind the plan's clock)
        to the last planned arrival of the goal's agents."""
        remaining = [(i, acts[self.state.completed[i]:]) for i, acts in enumerate(self.graph.actions)]
        frontier = min((left[0].time for _i, left in remaining if left), default=0)
        mine = set(self.tag_agents(tag))
        end = max((left[-1].time + 1 for i, left in remaining if left and i in mine), default=frontier)
        planned = max(0, end - frontier) * self.params.step_duration_s
        p = self.params
        limit = p.mission_time_factor * planned + p.mission_time_margin_s
        self._limits[tag] = (now_s + limit, f'{limit:.0f} s ({p.mission_time_factor:g} x the '
                                            f'planned {planned:.1f} s + {p.mission_time_margin_s:g} s)')

    def _merge(self, regoal, regoal_pose, new, added, now_s, tag, time_limit_s) -> str:
        step = self.params.step_duration_s
        now_step = int(math.floor((now_s - self.plan_t0_s) / step))
        released = [max(self.state.completed[i], a.sent_through) for i, a in enumerate(self.agents)]
        try:
            m = merge_plan(self.grid, self.paths, self.state.completed, released, regoal, new,
                           now_step, self.static_blocked, time_limit_s,
                           names=[a.name for a in self.agents] + [a.name for a in added],
                           covers=self.covers(added),
                           map_grid=getattr(self.planner, 'grid', self.grid))
        except MergeError as exc:
            return str(exc)
        n_old = len(self.agents)
        for i, a in enumerate(self.agents):
            d = m.dropped[i]
            if a.dispatched >= 0:
                a.dispatched -= d
            a.sent_through = max(a.sent_through - d, 0)
            a.seq_through = {q: max(t - d, 0) for q, t in a.seq_through.items()}
        for i in regoal:
            a = self.agents[i]
            if a.tag != tag and not a.canceled:
                self.preempted.setdefault(a.tag, []).append((a.name, tag))
            a.tag = tag
            a.sent_through = m.released[i]
            if a.dispatched > m.released[i]:
                a.dispatched = m.released[i]
            a.resend = a.goal_running        # its newer navigate goal goes out at the next step
            a.goal_pose = regoal_pose[i]
            a.arrived = False
            a.failed_reason = a.held_reason = ''
            a.seq_final[a.seq] = False       # its running goal ends at its released cells now
        self.agents.extend(added)
        self.paths = m.paths
        self._set_graph(m.completed)
        self.plan_t0_s += m.shift * step
        self._settled_since_s = None
        for a in self.agents[n_old:]:
            a.dispatched = -1
        return ''

    def tag_agents(self, tag: str) -> list[int]:
        return [i for i, a in enumerate(self.agents) if a.tag == tag]

    def tag_done(self, tag: str, now_s: float) -> bool:
        """Every agent of goal ``tag`` is settled (a lost one for ``rejoin_wait_s``), or the
        execution finished."""
        if self.finished or tag in self.expired:
            return True
        mine = [self.agents[i] for i in self.tag_agents(tag)]
        if not all(a.settled for a in mine):
            self._tag_since.pop(tag, None)
            return False
        if not any(a.lost for a in mine):
            return True
        since = self._tag_since.setdefault(tag, now_s)
        if any(a.lost and a.recovering for a in mine):
            self._tag_since[tag] = now_s
            return False
        return now_s - since >= self.params.rejoin_wait_s

    def cancel_tag(self, tag: str, now_s: float) -> list[GoalCommand]:
        """Cancel goal ``tag``. When no other goal's agent moves, as :meth:`cancel` (everyone parks
        in one of its own cells). Else each moving agent of the goal is re-planned to stop after the
        action it is in, or at the nearest cell where it is out of the others' way; it is
        reported canceled once parked (it stays the fleet's until then)."""
        if all(a.settled for a in self.agents if a.tag != tag):
            return self.cancel()
        step_time = 0.5
        for i in self.tag_agents(tag):
            a = self.agents[i]
            a.canceled = True
            if a.settled:
                continue
            k = min(max(self.state.completed[i], a.sent_through), self.state.completed[i] + 1)
            acts = self.graph.actions[i]
            stop = acts[k - 1].goal if k > 0 else self.graph.starts[i]
            seen, frontier = {stop}, [stop]
            candidates = []
            while frontier and len(candidates) < 40:
                cell = frontier.pop(0)
                candidates.append(cell)
                for nb in self.grid.neighbours(cell):
                    if nb not in seen:
                        seen.add(nb)
                        frontier.append(nb)
            theta = a.pose.theta if a.pose is not None else a.heading_rad
            for cell in candidates:
                x, y = self.grid.cell_to_world(cell)
                if self._merge({i: cell}, {i: Pose2D(x, y, theta)}, [], [], now_s, tag,
                               step_time) == '':
                    break
        return []

    def _replan(self, now_s: float) -> None:
        """Re-plan the agents that can still move, around the settled ones (blocked cells)."""
        assert self.state is not None
        blocked = set(self.static_blocked)
        movers: list[int] = []
        covers = self.covers()
        for i, a in enumerate(self.agents):
            if a.retired:
                continue
            if a.arrived or a.failed_reason or (a.lost and not a.rejoin_pending):
                blocked.update(self._covered(i, self.state.cell(i), covers))
                if a.lost or a.goal_running:
                    # Its movement authority: every cell of the sub-path it was ever sent in this
                    # plan, which it may still be driving or have stopped in (lost: its goal
                    # arrived, only the answers were lost or late, or it ended for want of a pose
                    # on the way; failed at the time limit: it parks in one of them).
                    acts = self.graph.actions[i]
                    for k in range(self.state.completed[i],
                                   min(max(a.dispatched, a.sent_through), len(acts))):
                        blocked.update(self._covered(i, acts[k].goal, covers))
                if (a.failed_reason or a.lost) and a.pose is not None:
                    # Where it was last seen: a robot stopped between two cells stands in both.
                    for c in disc_cells(self.grid, a.pose.x, a.pose.y,
                                        self.params.footprint_radius_m):
                        blocked.update(self._covered(i, c, covers))
            else:
                a.held_reason = ''
                movers.append(i)
        lost = [a.name for a in self.agents if a.lost]
        starts: dict[int, Cell] = {}
        for i in movers:
            a = self.agents[i]
            if a.rejoin_pending:
                try:
                    starts[i] = self.grid.world_to_cell(a.pose.x, a.pose.y)
                except (ValueError, AttributeError):
                    a.failed_reason = 'came back outside the map'
                    continue
                a.rejoin_pending = False
            else:
                starts[i] = self.state.cell(i)
        movers = [i for i in movers if i in starts]
        new_paths = {i: [self.state.cell(i)] for i in range(len(self.agents))}
        while movers:
            try:
                paths = self._call_planner(movers, [starts[i] for i in movers],
                                           [self.goal_cell(i) for i in movers],
                                           blocked - {starts[i] for i in movers})
            except PlanningError as exc:
                if exc.robot is None:
                    for i in movers:
                        self.agents[i].failed_reason = f're-planning failed: {exc}'
                    break
                culprit = movers[exc.robot]
                why = f'{exc.problem.value}: {exc.detail}'
                if lost:   # wait: the way may open when the lost robots come back
                    self.agents[culprit].held_reason = (f'held: no way around unresponsive '
                                                        f'{", ".join(lost)} ({why})')
                else:
                    self.agents[culprit].failed_reason = f're-planning around the failed robots: {why}'
                blocked.add(starts[culprit])
                movers.remove(culprit)
                continue
            except RuntimeError as exc:
                for i in movers:
                    self.agents[i].failed_reason = f're-planning failed: {exc}'
                break
            for i, p in zip(movers, paths):
                new_paths[i] = p
            break
        for i in range(len(self.agents)):
            if i in starts and not self.agents[i].failed_reason and not self.agents[i].held_reason:
                continue
            new_paths[i] = [starts.get(i, self.state.cell(i))]
        self._install([new_paths[i] for i in range(len(self.agents))], now_s)
        self.replans += 1

    # ----- inputs --------------------------------------------------------------------------------
    def on_pose(self, i: int, pose: Pose2D) -> None:
        """The agent's pose (map frame): completes the actions whose target cell it has reached."""
        a = self.agents[i]
        a.pose = pose
        if self.state is None or a.rejoin_pending:
            return
        r = self.params.arrive_radius_m
        if a.centring is not None:
            # Its goal takes it back to the centre of the cell it left first (a goal sent again, or
            # after a re-plan, from off-centre): a robot that stopped near its next cell drives back
            # through the cells behind it, so no action is complete before it has been there.
            cx, cy = self.grid.cell_to_world(a.centring)
            if math.hypot(pose.x - cx, pose.y - cy) >= r:
                return
            a.centring = None
        k = self.state.completed[i]
        limit = max(a.dispatched, 0)
        acts = self.graph.actions[i]
        while k < limit:
            cx, cy = self.grid.cell_to_world(acts[k].goal)
            if math.hypot(pose.x - cx, pose.y - cy) >= r:
                break
            k += 1
        if k > self.state.completed[i]:
            self.state.complete(i, k)

    def on_goal_answer(self, i: int, seq: int, accepted: bool, reason: str = '',
                       transient: bool = False) -> None:
        """``transient``: rejected while the robot is not heard (its server has no fresh pose
        either): not counted against ``max_goal_retries``; sent again once :meth:`on_fresh_pose`."""
        a = self.agents[i]
        if seq != a.seq or a.answered:       # an older goal's, or after the goal's result
            return
        a.answered = True
        a.unanswered_sends = 0
        if accepted:
            a.goal_running = True
        elif transient:
            self._await_pose(a)
        else:
            self._goal_failed(a, f'navigate goal rejected: {reason or "no reason given"}')

    def _await_pose(self, a: _Agent) -> None:
        a.goal_running = False
        a.awaiting_pose = True
        a.dispatched = -1 if a.dispatched >= 0 else a.dispatched

    def on_fresh_pose(self, i: int) -> None:
        """A pose of agent i arrived after its goal failed for want of one: send it again."""
        self.agents[i].awaiting_pose = False

    def on_goal_result(self, i: int, seq: int, succeeded: bool, message: str = '',
                       preempted: bool = False, transient: bool = False) -> None:
        """A navigate goal ended. Results of goals older than the last one sent are ignored.

        ``transient``: it failed for a reason that passes (the server saw a stale pose for a moment):
        it is sent again, once :meth:`on_fresh_pose` says the robot is heard again, without counting
        against ``max_goal_retries`` (a robot that stays silent is caught by the liveness check).
        ``preempted``: the current goal was preempted, which the fleet did not do (its own newer
        goals make the older ones stale): someone else commands the robot, the fleet does not
        fight it and fails the agent with the reason."""
        a = self.agents[i]
        if seq != a.seq:
            return
        a.goal_running = False
        a.answered = True
        a.unanswered_sends = 0
        if succeeded:
            a.centring = None
            through = a.seq_through.get(seq, 0)
            if self.state is not None and through > self.state.completed[i]:
                self.state.complete(i, through)
            if a.seq_final.get(seq) and through >= len(self.graph.actions[i]):
                a.arrived = True
            a.retries = 0
        elif transient:
            self._await_pose(a)
        elif preempted:
            a.failed_reason = (f'its navigate goal was preempted by another client '
                               f'({message or "no reason given"})')
        else:
            self._goal_failed(a, f'navigate goal failed: {message or "no reason given"}')

    def _goal_failed(self, a: _Agent, why: str) -> None:
        a.goal_running = False
        a.retries += 1
        if a.retries > self.params.max_goal_retries:
            a.failed_reason = why
        else:
            a.dispatched = -1 if a.dispatched >= 0 else a.dispatched   # re-send at the next step

    def set_unresponsive(self, i: int, reason: str, now_s: float, recovering: bool = False) -> None:
        """Liveness verdict for agent i: '' = responsive. ``recovering``: unresponsive, but heard
        again (fresh poses): the mission does not end while it waits for such an agent."""
        a = self.agents[i]
        a.recovering = bool(reason) and recovering
        if reason and not a.lost:
            a.lost_reason = reason
            a.lost_since_s = now_s
            a.lost_replans = self.replans
            a.goal_running = False
        elif not reason and a.lost:
            a.lost_reason = ''
            a.lost_since_s = math.nan
            a.awaiting_pose = False
            if a.arrived or a.failed_reason:
                return
            if a.lost_replans == self.replans and self._where_the_graph_has_it(i):
                # A short silence: nothing was re-planned around it and it is where its plan has
                # it, so it carries on (its goal is sent again).
                a.dispatched = -1 if a.dispatched >= 0 else a.dispatched
                return
            a.rejoin_pending = True

    def _where_the_graph_has_it(self, i: int) -> bool:
        """True if agent i's pose is within half a cell of its cell or of the cell it moves into."""
        a = self.agents[i]
        if self.state is None or a.pose is None:
            return False
        cells = [self.state.cell(i), self.state.next_cell(i)]
        half = 0.5 * self.grid.cell_size_m
        return any(c is not None and math.dist(self.grid.cell_to_world(c), (a.pose.x, a.pose.y)) <= half
                   for c in cells)

    def cancel(self) -> list[GoalCommand]:
        """End the mission as canceled. Returns the goals that park each moving agent at the centre
        of whichever of its two cells (the one it left, the one it was released into) is nearer: both
        are still reserved for it by the graph, so no other robot is there."""
        self.canceled = True
        self.finished = True
        if self.state is None:
            return []
        return [cmd for cmd in map(self._park, range(len(self.agents))) if cmd is not None]

    def _park(self, i: int) -> GoalCommand | None:
        """The goal that parks agent i, if it moves, at the centre of the nearer of its two cells
        (the one it left, the one it was released into), or None."""
        a = self.agents[i]
        if not a.goal_running or a.pose is None:
            return None
        cells = [self.state.cell(i)]
        if a.dispatched > self.state.completed[i] and self.state.next_cell(i) is not None:
            cells.append(self.state.next_cell(i))
        best = min(cells, key=lambda c: math.dist(self.grid.cell_to_world(c), (a.pose.x, a.pose.y)))
        x, y = self.grid.cell_to_world(best)
        a.seq += 1
        return GoalCommand(i, a.seq, [(x, y, a.pose.theta)], [], self.state.completed[i], False)

    def _expire(self, now_s: float) -> list[GoalCommand]:
        """Goals past their time limit: each agent of theirs not arrived fails with why, and the
        moving ones are parked (the goals returned); an unresponsive one keeps its verdict."""
        out = []
        for tag, (deadline_s, limit) in self._limits.items():
            if tag in self.expired or now_s < deadline_s or not self.tag_agents(tag):
                continue
            self.expired[tag] = limit
            for i in self.tag_agents(tag):
                a = self.agents[i]
                if a.arrived or a.failed_reason or a.lost:
                    continue
                a.failed_reason = (f'not arrived within the time limit of {limit}: '
                                   f'{self._why_not_there(i, now_s)}')
                a.held_reason = ''
                cmd = self._park(i)
                if cmd is not None:
                    out.append(cmd)
        return out

    def _why_not_there(self, i: int, now_s: float) -> str:
        """What agent i is doing instead of being at its goal (for a failure's reason)."""
        a = self.agents[i]
        done, total = self.progress(i)
        where = f'{done} of {total} moves done'
        if a.goal_running and not a.answered:
            return (f'its navigate goal not answered for {now_s - a.unanswered_since_s:.1f} s '
                    f'({a.unanswered_sends} sent); {where}')
        if a.awaiting_pose:
            return f'its navigate goal failed for want of a pose, waiting for one; {where}'
        if a.held_reason:
            return f'{a.held_reason}; {where}'
        if a.rejoin_pending:
            return f'back after being unresponsive, waiting to be re-planned; {where}'
        blockers = self.blockers(i)
        if blockers and self.state.horizon(i) == self.state.completed[i]:
            return f'waiting for {", ".join(blockers)}; {where}'
        return f'moving; {where}'

    # ----- decisions -----------------------------------------------------------------------------
    def _quiet(self) -> bool:
        """Every agent that is not settled is waiting: no goal running, nothing released."""
        for i, a in enumerate(self.agents):
            if a.settled and not a.rejoin_pending:
                continue
            if a.goal_running:
                return False
            if not a.rejoin_pending and self.state.horizon(i) > self.state.completed[i]:
                return False
            if not a.rejoin_pending and len(self.graph.actions[i]) == 0 and not a.arrived:
                return False     # its final in-place goal is still to be sent
        return True

    def _needs_replan(self) -> bool:
        if any(a.rejoin_pending for a in self.agents):
            return True
        stuck = [i for i, a in enumerate(self.agents) if not a.settled and not self.state.done(i)]
        return bool(stuck) and any(a.lost or a.failed_reason for a in self.agents)

    def step(self, now_s: float) -> list[GoalCommand]:
        """The navigate goals to send now; also re-plans and ends the mission when it is time."""
        if self.finished or self.state is None:
            return []
        out = self._expire(now_s)
        if self._needs_replan() and self._quiet():
            self._replan(now_s)
        if all(a.settled for a in self.agents):
            if self._settled_since_s is None:
                self._settled_since_s = now_s
            lost = any(a.lost for a in self.agents)
            expired = all(a.tag in self.expired for a in self.agents)
            if any(a.lost and a.recovering for a in self.agents) and not expired:
                self._settled_since_s = now_s     # one is heard again: wait for its verdict
            if not lost or expired or now_s - self._settled_since_s >= self.params.rejoin_wait_s:
                self.finished = True
                return out
        else:
            self._settled_since_s = None
        for i, a in enumerate(self.agents):
            if a.settled or a.rejoin_pending or a.awaiting_pose:
                continue
            if (a.goal_running and not a.answered
                    and now_s - a.sent_s >= self.params.answer_timeout_s):
                a.resend = True        # its request or its answer was lost: send it again
            total = len(self.graph.actions[i])
            k0 = self.state.completed[i]
            h = self.state.horizon(i)
            if a.dispatched >= 0 and h <= a.dispatched and not a.resend:
                if not (a.dispatched == total == k0 and not a.goal_running and not a.arrived):
                    continue
                # re-goaled (a merge) where it stands: its final goal is still to be sent
            if h == k0 and k0 < total and not a.resend:
                # Nothing released yet: at most centre the robot in its cell, once.
                if a.dispatched < 0 and k0 == 0 and self._off_centre(i):
                    out.append(self._command(i, h, now_s))
                else:
                    a.dispatched = max(a.dispatched, k0)
                continue
            out.append(self._command(i, h, now_s))
        return out

    def _off_centre(self, i: int) -> bool:
        a = self.agents[i]
        if a.pose is None:
            return False
        cx, cy = self.grid.cell_to_world(self.state.cell(i))
        return math.hypot(a.pose.x - cx, a.pose.y - cy) > self.params.centre_tolerance_m

    def _command(self, i: int, through: int, now_s: float) -> GoalCommand:
        a = self.agents[i]
        acts = self.graph.actions[i]
        total = len(acts)
        k0 = self.state.completed[i]
        final = through == total
        waypoints: list[tuple[float, float, float]] = []
        times: list[float] = []
        step = self.params.step_duration_s
        first = a.dispatched < 0 and k0 == 0
        sx, sy = self.grid.cell_to_world(self.state.cell(i))
        a.centring = None
        if (first and self._off_centre(i)) or k0 == through:
            waypoints.append((sx, sy, a.heading_rad))
            times.append(0.0)
            a.centring = self.state.cell(i) if k0 < through else None
        for k in range(k0, through):
            cx, cy = self.grid.cell_to_world(acts[k].goal)
            waypoints.append((cx, cy, a.heading_rad))
            times.append(max(0.0, self.plan_t0_s + (acts[k].time + 1) * step - now_s))
        if final:
            x, y, _ = waypoints[-1]
            waypoints[-1] = (x, y, a.goal_pose.theta)
        unanswered = a.goal_running and not a.answered
        overdue = now_s - a.sent_s if unanswered else 0.0
        resent_after = overdue if overdue >= self.params.answer_timeout_s else 0.0
        if not unanswered:
            a.unanswered_since_s = now_s
            a.unanswered_sends = 0
        a.unanswered_sends += 1
        a.answered = False
        a.sent_s = now_s
        a.seq += 1
        a.resend = False
        a.dispatched = through
        a.sent_through = max(a.sent_through, through)
        a.seq_through[a.seq] = through
        a.seq_final[a.seq] = final
        a.goal_running = True
        return GoalCommand(i, a.seq, waypoints, times if self.params.follow_plan_timing else [],
                           through, final, resent_after)

    # ----- reporting -----------------------------------------------------------------------------
    def agent_state(self, i: int) -> AgentState:
        a = self.agents[i]
        if a.arrived:
            return AgentState.ARRIVED
        if a.failed_reason:
            return AgentState.FAILED
        if a.lost:
            return AgentState.UNRESPONSIVE
        if a.held_reason:
            return AgentState.WAITING
        if self.state is None or a.rejoin_pending:
            return AgentState.PLANNING
        if self.state.horizon(i) == self.state.completed[i] and not self.state.done(i):
            return AgentState.WAITING
        return AgentState.MOVING

    def cells_ahead(self, i: int) -> list[Cell]:
        """The cells agent i is still planned through, from the one its plan has it in (empty
        before a plan)."""
        if self.state is None or i >= len(self.paths):
            return []
        return list(dict.fromkeys(self.paths[i][self.state.completed[i]:]))

    def sent_path_done(self, i: int) -> bool:
        """Agent i's poses complete every action of the navigate goal it was last sent: its
        navigate server is finishing it or done (its feedback then stops, while the result may
        still be on its way)."""
        a = self.agents[i]
        return (self.state is not None and a.goal_running and a.dispatched >= 0
                and self.state.completed[i] >= a.dispatched)

    def progress(self, i: int) -> tuple[int, int]:
        """(actions complete, actions planned) of agent i in the current plan."""
        if self.state is None:
            return 0, 0
        return self.state.completed[i], len(self.graph.actions[i])

    def blockers(self, i: int) -> list[str]:
        """Names of the agents agent i waits for (empty when it is not waiting)."""
        if self.state is None or self.state.done(i):
            return []
        k = self.state.completed[i]
        return sorted({self.agents[o].name for o, _ in self.state.blockers(i, k)})

    def outcomes(self, tag: str | None = None) -> list[AgentOutcome]:
        """Each agent's outcome (of goal ``tag`` only, if given, with the agents a newer goal took
        over from it: CANCELED, 'NAME preempted by a newer fleet goal (fleet goal ID)')."""
        out = []
        for a in self.agents:
            if tag is not None and a.tag != tag:
                continue
            if a.canceled and (a.arrived or self.canceled):
                out.append(AgentOutcome(a.name, MissionError.CANCELED, 'canceled', a.pose))
            elif a.arrived:
                out.append(AgentOutcome(a.name, MissionError.NONE, '', a.pose))
            elif a.lost:
                out.append(AgentOutcome(a.name, MissionError.ROBOT_UNRESPONSIVE,
                                        f'{a.name} unresponsive: {a.lost_reason}', a.pose))
            elif a.failed_reason:
                out.append(AgentOutcome(a.name, MissionError.ROBOT_FAILED,
                                        f'{a.name} failed: {a.failed_reason}', a.pose))
            elif a.held_reason:
                out.append(AgentOutcome(a.name, MissionError.ROBOT_FAILED,
                                        f'{a.name} failed: {a.held_reason}', a.pose))
            elif self.canceled:
                out.append(AgentOutcome(a.name, MissionError.CANCELED, 'canceled', a.pose))
            else:
                out.append(AgentOutcome(a.name, MissionError.UNKNOWN, 'mission not finished', a.pose))
        for name, newer in self.preempted.get(tag, []) if tag is not None else []:
            a = self.agents[self.index(name)]
            out.append(AgentOutcome(name, MissionError.CANCELED,
                                    f'{name} preempted by a newer fleet goal (fleet goal {newer[:8]})',
                                    a.pose))
        return out

    def error(self, tag: str | None = None) -> tuple[MissionError, str]:
        """The mission's (or goal ``tag``'s) result code and message (NONE, '' when every agent
        arrived)."""
        if self.planning_error:
            return MissionError.PLANNING_FAILED, f'planning failed: {self.planning_error}'
        mine = [a for a in self.agents if tag is None or a.tag == tag]
        if self.canceled or any(a.canceled for a in mine):
            return MissionError.CANCELED, 'canceled'
        outs = self.outcomes(tag)
        lost = [o for o in outs if o.error_code == MissionError.ROBOT_UNRESPONSIVE]
        missing = [o for o in outs if o.error_code not in (MissionError.NONE, MissionError.CANCELED)]
        if missing and any(a.tag in self.expired for a in mine):
            # Every robot not arrived, each with why (the unresponsive ones as well).
            return (MissionError.ROBOT_UNRESPONSIVE if lost else MissionError.ROBOT_FAILED,
                    f'time limit passed with {len(missing)} of {len(mine)} robot(s) not arrived: '
                    + '; '.join(o.error_msg for o in missing))
        if lost:
            return MissionError.ROBOT_UNRESPONSIVE, '; '.join(o.error_msg for o in lost)
        failed = [o for o in outs if o.error_code != MissionError.NONE]
        if failed:
            code = failed[0].error_code
            return (code if code != MissionError.UNKNOWN else MissionError.ROBOT_FAILED,
                    '; '.join(o.error_msg for o in failed))
        return MissionError.NONE, ''


def grid_planner(grid: Grid, algorithm: str = 'auto', time_limit_s: float = 5.0, seed: int = 0) -> Planner:
    """A :data:`Planner` over ``grid`` with :func:`omnifleet_core.planning.plan_paths`.

    Plans whose dependency graph has a cycle (robots rotating in a closed loop in one timestep,
    which robots cannot execute one at a time) are replaced: prioritized SIPP and LaCAM with other
    seeds are tried within the time limit; RuntimeError if no acyclic plan was found.
    """
    import time

    from omnifleet_core.planning import plan_paths

    def planner(starts: list[Cell], goals: list[Cell], blocked: set[Cell]) -> list[list[Cell]]:
        g = grid
        if blocked:
            mask = grid.blocked.copy()
            for col, row in blocked:
                if grid.in_bounds((col, row)):
                    mask[row, col] = True
            g = Grid(mask, cell_size_m=grid.cell_size_m, name=grid.name)
        deadline = time.monotonic() + time_limit_s
        attempts = [(algorithm, seed)] + [(a, seed + k) for k in range(1, 50) for a in ('sipp', 'lacam')]
        message, cyclic = '', False
        for algo, s in attempts:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            result = plan_paths(g, starts, goals, algorithm=algo, time_limit_s=left, seed=s)
            if not result.solved:
                message = result.message or 'no plan found'
                continue
            if DependencyGraph.from_paths(result.paths).find_cycle() is None:
                return result.paths
            cyclic = True
        if cyclic:      # the better reason, even when a later attempt ran out of time
            message = 'every plan found has robots rotating in a closed loop (a dependency cycle)'
        raise RuntimeError(message or f'no plan found within {time_limit_s:g} s')

    return planner
