"""Robots an undock left off their cells' centres, sent back there before they take a task (no ROS).

A pair task ends with both robots off their cells' centres: the docked pair's centre stood on the
drop-off cell's centre, so robot_a is half the docked spacing (0.15 m) off, and robot_b separated
further outward, its body over the next cell. A robot off its centre covers two cells. The fleet then
sees a neighbour's start cell as blocked ('start ... is a blocked cell'), and a neighbour's centring
move at the start of its next mission can touch it (in a 20-robot shift: robot_b at x 8.55 m, robot_a
at 8.10 m, the cells' centres at 8.25 and 8.75 m).

The task dispatcher keeps such robots from allocation and sends each a FleetMove to its own cell's
centre, one robot at a time, first a robot whose centre is clear of every other robot (robot_b,
which moves away from robot_a; robot_a then has room). Positions are map-frame metres, times the
caller's monotonic clock [s].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable

Point = tuple[float, float]

AT_CENTRE_M = 0.03      # closer than this to its cell's centre a robot is parked (the fleet's
                        # execution centre_tolerance_m)
CLEARANCE_M = 0.05      # a centre is clear when every other robot is two footprints plus this away
RETRY_S = 2.0           # a park move refused or failed is sent again after this long times the
                        # failures so far (the fleet may refuse it while robots pass)
ATTEMPTS = 6            # park moves per robot before it is given up (released as it stands)
GIVE_UP_S = 60.0        # a robot still unparked this long after its undock is given up


@dataclass
class _Waiting:
    since: float
    attempts: int = 0
    retry_at: float = 0.0


class Parking:
    """The robots to park, in the order added, and the one park move in flight."""

    def __init__(self, footprint_radius_m: float):
        self.min_gap_m = 2.0 * footprint_radius_m + CLEARANCE_M
        self.waiting: dict[str, _Waiting] = {}
        self.in_flight = ''

    def add(self, robots: Iterable[str], now: float) -> None:
        for name in robots:
            self.waiting.setdefault(name, _Waiting(now))

    def holds(self, name: str) -> bool:
        """True while ``name`` waits to be parked (it takes no task until then)."""
        return name in self.waiting

    def expired(self, now: float) -> list[str]:
        """Gives up the robots that used their attempts or waited GIVE_UP_S; a line for each."""
        lines = []
        for name, w in list(self.waiting.items()):
            if name != self.in_flight and (w.attempts >= ATTEMPTS or now - w.since >= GIVE_UP_S):
                del self.waiting[name]
                lines.append(f'{name} stays off its cell\'s centre: {w.attempts} park move(s) in '
                             f'{now - w.since:.0f} s did not bring it there')
        return lines

    def next(self, now: float, poses: dict[str, Point], centre_of: Callable[[Point], Point],
             ready: Callable[[str], bool]) -> tuple[str, Point] | None:
        """The robot to send to its cell's centre now and that centre, marked in flight; None if
        one is in flight or none can go. ``poses``: every robot of the fleet; ``ready(name)``: the
        fleet holds it idle and uncommanded. A waiting robot already at its centre is released."""
        if self.in_flight:
            return None
        for name, w in list(self.waiting.items()):
            pose = poses.get(name)
            if pose is None or now < w.retry_at or not ready(name):
                continue
            centre = centre_of(pose)
            if math.dist(pose, centre) <= AT_CENTRE_M:
                del self.waiting[name]
                continue
            if all(math.dist(centre, p) >= self.min_gap_m for n, p in poses.items() if n != name):
                w.attempts += 1
                self.in_flight = name
                return name, centre
        return None

    def ended(self, name: str, succeeded: bool, why: str, now: float) -> str:
        """The park move of ``name`` ended; returns the line to log. A success releases the robot."""
        self.in_flight = ''
        w = self.waiting.get(name)
        if w is None:
            return ''
        if succeeded:
            del self.waiting[name]
            return f'{name} parked at its cell\'s centre'
        w.retry_at = now + RETRY_S * w.attempts
        return f'{name}: park move {w.attempts} failed ({why}); again in {RETRY_S * w.attempts:.0f} s'
