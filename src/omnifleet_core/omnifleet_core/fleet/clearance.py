"""Which standing robots move, and where, so that a task's next step gets its room (pure Python,
no ROS).

A step of a task (a move, a dock, a carry, an undock) needs cells (its *swept* cells) that robots
standing still may take. Each standing robot has a :class:`Role`:

- ``ASIDE``: idle, or its single-robot task is held up between steps: it may be sent to a spare
  cell, where it stays;
- ``ALONG``: it stands between its own task's steps where that task put it (a pair staged for its
  dock): it may step out of the way and back within one joint move, its goal where it stands;
- ``FIXED``: moving, docking, docked, or not the dispatcher's to move: its body is a wall.

An ``ASIDE`` robot in the swept cells goes to the nearest spare cell it can reach around the other
robots' bodies. Walled in (in a one-cell aisle, a staged robot on each side), it goes to the nearest
spare cell it can reach around the ``FIXED`` bodies only, and the robots on its route come along in
the same move, each with its goal where it stands: the fleet plans them as one MAPF problem and
lets them step aside and back. For a move step (``joint``), the ``ALONG`` robots on the swept cells
come along in the step's own move the same way. Without this, two tasks waited on each other for
ever: in a 20-robot shift a pair was staged on both sides of a held-up robot that had to pass one of
them to leave, and the pair's dock waited for that robot to leave.

Cells are the grid's (col, row).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Iterable, Mapping

from omnifleet_core.fleet.zones import Cell, spare_route
from omnifleet_core.planning import Grid


class Role(enum.Enum):
    ASIDE = 'aside'
    ALONG = 'along'
    FIXED = 'fixed'


@dataclass(frozen=True)
class Standing:
    """A robot standing still: the cell it stands in, the cells its body takes, its role."""

    cell: Cell
    body: frozenset
    role: Role


@dataclass
class Clearance:
    """``aside``: {robot: the spare cell it is sent to}; ``along``: the robots that come along in
    the same move, each to where it stands."""

    aside: dict = field(default_factory=dict)
    along: list = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.aside or self.along)


def clearance(grid: Grid, swept: Iterable[Cell], robots: Mapping[str, Standing], used: set,
              exclude: Iterable[str] = (), joint: bool = False) -> Clearance:
    """Who moves so that nobody standing takes a cell of ``swept`` (see the module docstring).

    ``robots``: every robot standing still, by name; ``used``: cells no robot may be sent to (the
    swept cells are added); ``exclude``: the step's own robots (never sent aside, never taken along
    for the swept cells; they may come along on another robot's route); ``joint``: the step is a
    move planned with the robots that come along (its ``ALONG`` robots on the swept cells join it).
    """
    swept, skip = set(swept), set(exclude)
    used = set(used) | swept
    out = Clearance()

    def walls(of: str, roles) -> set:
        return {c for n, r in robots.items() if n != of and r.role in roles for c in r.body}

    for name, robot in robots.items():
        if robot.role is not Role.ASIDE or name in skip or not swept & robot.body:
            continue
        route = spare_route(grid, robot.cell, used, walls(name, Role) - {robot.cell})
        if not route:       # walled in: around the fixed bodies, the others on its route come along
            route = spare_route(grid, robot.cell, used, walls(name, {Role.FIXED}) - {robot.cell})
            if not route:
                continue
            on_route = set(route)
            out.along += [n for n, r in robots.items()
                          if n != name and r.role is not Role.FIXED and n not in out.aside
                          and n not in out.along and on_route & r.body]
        out.aside[name] = route[-1]
        used.add(route[-1])
    if joint and not out.aside:
        out.along += [n for n, r in robots.items()
                      if r.role is Role.ALONG and n not in skip and n not in out.along
                      and swept & r.body]
    out.along = [n for n in out.along if n not in out.aside]
    return out
