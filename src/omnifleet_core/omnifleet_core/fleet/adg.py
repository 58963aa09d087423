"""Action-dependency-graph (ADG) execution of a multi-robot grid plan (pure Python, no ROS).

Reference: W. Hoenig, S. Kiesel, A. Tinka, J. W. Durham, N. Ayanian, "Persistent and Robust Execution
of MAPF Schedules in Warehouses", IEEE RA-L 4(2), 2019.

A plan gives each agent a path of cells, one per timestep. Dropping the waits leaves each agent a
sequence of *move actions* ``(from_cell -> to_cell, planned start timestep)``. Two kinds of
dependency order the actions:

* type 1: an agent's actions run in its own order;
* type 2: if agent i leaves cell v with action k at planned time t_k, and another agent j enters v with
  action l planned at t_l >= t_k, then (j, l) may start only once (i, k) is *complete* (i has arrived
  in the cell after v). So a robot never enters a cell until every robot planned to occupy it earlier
  has left it, whatever the delays: the execution is collision- and deadlock-free for any timing
  (the graph of a valid plan is acyclic because every edge goes forward in planned time).

An agent may cover several cells (a coupled pair, fleet/pairs.py: its cell and offsets from it). Then
a move leaves the cells it covered only before and enters the cells it covers only after, and the
type-2 dependencies are per cell entered: a pair never moves into a cell until every agent planned
there earlier has left it, and the reverse.

:class:`DependencyGraph` builds the graph; :class:`AdgState` tracks which actions are complete and
how far each agent may go (its *release horizon*: the actions up to its next unmet dependency).
"""
from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Sequence

Cell = tuple[int, int]


@dataclass(frozen=True)
class MoveAction:
    """One move of one agent: from ``start`` to ``goal`` (4-neighbour cells), planned to begin at
    timestep ``time`` (and to arrive at ``time + 1``). ``index`` is its place in the agent's list."""

    agent: int
    index: int
    start: Cell
    goal: Cell
    time: int


def moves_from_path(agent: int, path: Sequence[Cell]) -> list[MoveAction]:
    """The move actions of one path (one cell per timestep, waits included): waits are dropped."""
    cells = [(int(c[0]), int(c[1])) for c in path]
    out: list[MoveAction] = []
    for t in range(1, len(cells)):
        if cells[t] != cells[t - 1]:
            out.append(MoveAction(agent, len(out), cells[t - 1], cells[t], t - 1))
    return out


@dataclass
class DependencyGraph:
    """The ADG of a plan: per agent its move actions, and per action its type-2 dependencies.

    Attributes:
        starts: each agent's start cell (first cell of its path).
        actions: ``actions[i]`` the move actions of agent i in order.
        depends_on: ``depends_on[i][k]`` the (agent, action index) pairs that must be complete before
            action k of agent i may start; only the latest action of each other agent is kept (its
            earlier actions are implied by type-1 order).
    """

    starts: list[Cell]
    actions: list[list[MoveAction]]
    depends_on: list[list[tuple[tuple[int, int], ...]]] = field(default_factory=list)

    @classmethod
    def from_paths(cls, paths: Sequence[Sequence[Cell]],
                   covers: Sequence[Sequence[Cell] | None] | None = None) -> 'DependencyGraph':
        """The graph of ``paths``; ``covers[i]`` the cell offsets (dcol, drow) agent i covers
        around its path's cell (None, or no ``covers``: its cell only; empty: no cell, an agent
        that left the plan)."""
        if any(len(p) == 0 for p in paths):
            raise ValueError('paths: every agent needs a path of at least one cell (its start)')
        starts = [(int(p[0][0]), int(p[0][1])) for p in paths]
        actions = [moves_from_path(i, p) for i, p in enumerate(paths)]

        def footprint(agent: int, cell: Cell) -> set[Cell]:
            offsets = covers[agent] if covers is not None else None
            if offsets is None:
                return {cell}
            return {(cell[0] + dc, cell[1] + dr) for dc, dr in offsets}

        # Per action the cells it enters; per cell the departures from it in planned-time order:
        # (time, agent, index).
        entering: list[list[set[Cell]]] = []
        leaving: dict[Cell, list[tuple[int, int, int]]] = {}
        for acts in actions:
            per_agent = []
            for a in acts:
                before, after = footprint(a.agent, a.start), footprint(a.agent, a.goal)
                for c in before - after:
                    leaving.setdefault(c, []).append((a.time, a.agent, a.index))
                per_agent.append(after - before)
            entering.append(per_agent)
        for events in leaving.values():
            events.sort()
        depends_on: list[list[tuple[tuple[int, int], ...]]] = []
        for acts, enters in zip(actions, entering):
            per_agent = []
            for a, cells in zip(acts, enters):
                latest: dict[int, int] = {}
                for cell in cells:
                    events = leaving.get(cell, [])
                    # Departures from the cell planned no later than this entry:
                    # (t, agent, index) <= (a.time, inf).
                    upto = bisect_right(events, (a.time, len(paths), 1 << 30))
                    for _t, other, k in events[:upto]:
                        if other != a.agent:
                            latest[other] = max(latest.get(other, -1), k)
                per_agent.append(tuple(sorted(latest.items())))
            depends_on.append(per_agent)
        return cls(starts, actions, depends_on)

    @property
    def agent_count(self) -> int:
        return len(self.actions)

    def edge_count(self) -> int:
        """Number of type-2 edges kept (for statistics)."""
        return sum(len(d) for per in self.depends_on for d in per)

    def find_cycle(self) -> list[tuple[int, int]] | None:
        """A cycle of dependencies (agent, action index) if there is one, else None.

        A valid MAPF plan may still make robots move in a closed rotation (each into the cell the
        next one leaves, all at the same timestep): robots cannot execute that one at a time, and
        the graph then has a cycle. Such a plan must be replaced (see ``execution.grid_planner``).
        """
        succ: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for j, per in enumerate(self.depends_on):
            for l, deps in enumerate(per):
                for dep in deps:
                    succ.setdefault(dep, []).append((j, l))
        colour: dict[tuple[int, int], int] = {}       # 1 on the stack, 2 done
        for i, acts in enumerate(self.actions):
            for k in range(len(acts)):
                root = (i, k)
                if root in colour:
                    continue
                stack = [(root, iter(self._successors(root, succ)))]
                path = [root]
                colour[root] = 1
                while stack:
                    node, it = stack[-1]
                    nxt = next(it, None)
                    if nxt is None:
                        colour[node] = 2
                        stack.pop()
                        path.pop()
                    elif colour.get(nxt) == 1:
                        return path[path.index(nxt):]
                    elif nxt not in colour:
                        colour[nxt] = 1
                        stack.append((nxt, iter(self._successors(nxt, succ))))
                        path.append(nxt)
        return None

    def _successors(self, node: tuple[int, int], succ: dict) -> list[tuple[int, int]]:
        i, k = node
        out = list(succ.get(node, ()))
        if k + 1 < len(self.actions[i]):
            out.append((i, k + 1))          # type 1: the agent's next action
        return out

    def goal_cell(self, agent: int) -> Cell:
        acts = self.actions[agent]
        return acts[-1].goal if acts else self.starts[agent]


class AdgState:
    """Which actions are complete, and the release horizon of each agent.

    ``completed[i]`` = number of agent i's actions complete (actions ``0 .. completed[i]-1``).
    An action may start when every dependency is complete; :meth:`horizon` is the number of actions
    agent i may have done once it has run every action it is allowed to start now.
    """

    def __init__(self, graph: DependencyGraph):
        self.graph = graph
        self.completed = [0] * graph.agent_count

    def cell(self, agent: int) -> Cell:
        """The cell agent ``agent`` is in (or last arrived in) by the completed actions."""
        k = self.completed[agent]
        return self.graph.actions[agent][k - 1].goal if k > 0 else self.graph.starts[agent]

    def next_cell(self, agent: int) -> Cell | None:
        """The goal of the agent's next action, or None when it has no action left."""
        k = self.completed[agent]
        acts = self.graph.actions[agent]
        return acts[k].goal if k < len(acts) else None

    def is_enabled(self, agent: int, index: int) -> bool:
        """True if every type-2 dependency of action ``index`` of ``agent`` is complete."""
        return all(self.completed[other] > k for other, k in self.graph.depends_on[agent][index])

    def blockers(self, agent: int, index: int) -> list[tuple[int, int]]:
        """The dependencies of the action that are not yet complete (agent, action index)."""
        return [(o, k) for o, k in self.graph.depends_on[agent][index] if self.completed[o] <= k]

    def horizon(self, agent: int) -> int:
        """The largest n >= completed such that actions completed .. n-1 are all enabled."""
        n = self.completed[agent]
        total = len(self.graph.actions[agent])
        while n < total and self.is_enabled(agent, n):
            n += 1
        return n

    def complete(self, agent: int, count: int) -> None:
        """Mark agent's actions up to ``count`` (exclusive) complete.

        Raises ValueError if that would complete an action whose dependencies are not complete (the
        robot moved into a cell it had not been released into), or goes past the agent's actions.
        """
        total = len(self.graph.actions[agent])
        if not 0 <= count <= total:
            raise ValueError(f'count: agent {agent} has {total} actions, got {count}')
        for k in range(self.completed[agent], count):
            if not self.is_enabled(agent, k):
                raise ValueError(f'agent {agent} action {k}: completed before its dependencies '
                                 f'{self.blockers(agent, k)}')
            self.completed[agent] = k + 1

    def done(self, agent: int) -> bool:
        return self.completed[agent] >= len(self.graph.actions[agent])

    def all_done(self) -> bool:
        return all(self.done(i) for i in range(self.graph.agent_count))

    def deadlocked(self, active: Sequence[int] | None = None) -> bool:
        """True if no agent in ``active`` (default all) that is not done can start its next action."""
        agents = range(self.graph.agent_count) if active is None else active
        pending = [i for i in agents if not self.done(i)]
        return bool(pending) and all(self.horizon(i) == self.completed[i] for i in pending)
