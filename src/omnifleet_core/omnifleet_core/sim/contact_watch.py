"""Robot-robot contacts watched from true poses that arrive one robot at a time (no rclpy).

When the robots are simulated in separate processes (one plant per robot: the split launch, a
simulator per robot computer), no plant sees two robots, so no simulator can find them touching.
``ContactWatch`` is the fleet side's check: fed each robot's ground-truth position as it arrives, it
reports a contact that begins (the footprint discs of ``omnifleet_core.sim.contacts`` overlap, latest
pose of each robot) as a ``Collision`` of kind ROBOT, once per pair until the two have separated by
``separation_m``, as ``CollisionMonitor`` does. It only reports: unlike the simulator in one process,
it cannot stop the robots at the touch (their plants are elsewhere).

The poses of two robots come from different messages, at most one ground-truth period apart (20 ms
at 50 Hz: 4 mm at 0.2 m/s), which is the watch's resolution. A robot whose last pose is older than
``max_age_s`` (stamps) is where nobody knows (its link is down, its simulator stalled): it is left
out until its next pose, rather than judged where it was (a robot driving past that spot is no
contact).
"""
from __future__ import annotations

import math
from typing import Sequence

from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim.contacts import Collision, ContactKind, robot_contacts


class ContactWatch:
    def __init__(self, names: Sequence[str], radius_m: float = DEFAULT_ROBOT.footprint_radius_m,
                 separation_m: float = 0.02, max_age_s: float = 0.5):
        if len(set(names)) != len(names) or not names:
            raise ValueError(f'names: distinct robot names needed, got {list(names)}')
        if not (radius_m > 0 and math.isfinite(radius_m)):
            raise ValueError(f'radius_m: must be a finite number > 0 m, got {radius_m}')
        if not (separation_m >= 0 and math.isfinite(separation_m)):
            raise ValueError(f'separation_m: must be a finite number >= 0 m, got {separation_m}')
        if not (max_age_s > 0 and math.isfinite(max_age_s)):
            raise ValueError(f'max_age_s: must be a finite number > 0 s, got {max_age_s}')
        self.max_age_s = float(max_age_s)
        self.names = list(names)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.radius_m = float(radius_m)
        self.separation_m = float(separation_m)
        n = len(self.names)
        self.x = [math.nan] * n
        self.y = [math.nan] * n
        self.t = [math.nan] * n
        self.vx = [0.0] * n
        self.vy = [0.0] * n
        self.active: set[tuple[int, int]] = set()    # pairs in contact (not yet separated)
        self.collisions: list[Collision] = []

    def update(self, name: str, t_s: float, x: float, y: float) -> list[Collision]:
        """Robot ``name`` is at (x, y) [m, map frame] at time ``t_s`` [s]: the contacts that began."""
        i = self.index.get(name)
        if i is None:
            raise ValueError(f'robot {name!r} is not watched (watched: {", ".join(self.names)})')
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(t_s)):
            return []
        dt = t_s - self.t[i]
        if dt > 0 and math.isfinite(self.x[i]):
            self.vx[i], self.vy[i] = (x - self.x[i]) / dt, (y - self.y[i]) / dt
        self.x[i], self.y[i], self.t[i] = float(x), float(y), float(t_s)
        for pair in list(self.active):
            a, b = pair
            if math.hypot(self.x[a] - self.x[b], self.y[a] - self.y[b]) \
                    > 2 * self.radius_m + self.separation_m:
                self.active.discard(pair)
        began = []
        known = [j == i or t_s - self.t[j] <= self.max_age_s for j in range(len(self.names))]
        xs = [x if k else math.nan for x, k in zip(self.x, known)]
        for c in robot_contacts(xs, self.y, self.radius_m):
            pair = (c.robot, c.other)
            if pair in self.active:
                continue
            self.active.add(pair)
            closing = -((self.vx[c.robot] - self.vx[c.other]) * c.normal[0]
                        + (self.vy[c.robot] - self.vy[c.other]) * c.normal[1])
            began.append(Collision(t_s=float(t_s), kind=ContactKind.ROBOT, robot=c.robot,
                                   other=c.other, point=c.point, closing_speed_mps=max(0.0, closing),
                                   depth_m=c.depth_m, detail='seen on ground truth by the contact watch',
                                   stopped=False))
        self.collisions += began
        return began
