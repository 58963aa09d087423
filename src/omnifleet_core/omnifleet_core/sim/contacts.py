"""Contacts in the simulated world: robot footprints against the map and against each other.

Ground truth, simulation only. A robot's footprint is the disc of radius R
(``RobotParams.footprint_radius_m``, 0.15 m) about its true position (map frame). A blocked cell
(col, row) of a ``Grid`` of cell size s is the closed square [col s, (col + 1) s] x [row s, (row + 1) s];
outside the map counts as blocked (the map's boundary, as in ``Grid.inflated``). Penetration depth:
R minus the distance from the centre to the nearest point of the square (of the other disc: R_a + R_b
minus the centre distance). A **contact** is a depth > 0: touching exactly is not one (the planner's
inflated grid allows touching too).

Excepted (never a collision): the members of a latched pair (``FleetPlant.couple``) and, after the
latch releases, the same two robots until they have separated by ``separation_m``; a docking robot's
contact with the robot its armed latch faces is the latch's (``docking/latch.py``): inside the capture
envelope it latches (no collision), outside it the robots bump, which ``CollisionMonitor`` reports as a
collision of kind ``DOCKING`` (the latch's rebound is its physical response).

``CollisionMonitor`` watches a ``FleetPlant`` after every step and is the simulator's response:
  * a contact that begins is a ``Collision`` (one per robot, or latched pair, and the map, one per
    pair of robots, until they have separated by ``separation_m``, 2 cm: a robot still pressing in is
    the same collision);
  * the robots involved stop where their footprints first touched (the step is cut: each is put back
    along its path of that step to the last pose without overlap, found by bisection) and their motors
    stall (commanded and actual wheel speeds zero); their encoders keep what the wheels turned in that
    step (the wheels slipped at the impact);
  * while a robot touches an obstacle or a robot (within ``touch_m``), a wheel command whose motion
    would push its footprint further into it is not obeyed (``gate``: wheels held at zero); a command
    that moves it away or along the obstacle is. A robot that hits a rack stops there and stays until it
    is told to back off; anything that still gets in (a pair, a late gate) is cut again, not counted
    again.
"""
from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.kinematics import forward_kinematics
from omnifleet_core.planning.grid import Grid
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


class ContactKind(enum.Enum):
    """What a footprint touched. The values are the Collision message's KIND_* constants."""

    OBSTACLE = 0     # a blocked cell of the map
    BOUNDARY = 1     # the map's edge (outside the map is blocked)
    ROBOT = 2        # another robot
    DOCKING = 3      # the robot its armed latch faces, outside the capture envelope (a bump)


@dataclass(frozen=True)
class Contact:
    """One overlap (or touch, with a margin) at one instant [m, map frame]."""

    kind: ContactKind
    robot: int                       # index of the robot whose footprint it is
    other: int | None                # the other robot (ROBOT), else None
    cell: tuple[int, int] | None     # the blocked (or outside) cell (OBSTACLE, BOUNDARY), else None
    depth_m: float                   # penetration depth (> 0: overlap)
    point: tuple[float, float]       # the obstacle's point nearest to the robot's centre
    normal: tuple[float, float]      # unit vector from that point toward the robot's centre

    def key(self, body=lambda i: i) -> tuple:
        """What makes it the same collision: a body and the map, or a pair of robots; ``body`` maps
        a robot to its rigid body (a latched pair's members to one)."""
        if self.kind is ContactKind.ROBOT:
            return ('robots', min(self.robot, self.other), max(self.robot, self.other))
        return ('map', body(self.robot))


def _unit(dx: float, dy: float) -> tuple[float, float]:
    d = math.hypot(dx, dy)
    return (dx / d, dy / d) if d > 0 else (0.0, 0.0)


def map_contacts(grid: Grid, x: Sequence[float], y: Sequence[float], radius_m: float,
                 margin_m: float = 0.0) -> list[Contact]:
    """Every blocked or outside cell that the discs of radius ``radius_m`` about (x[i], y[i]) reach
    deeper than ``-margin_m`` (margin 0: overlaps only; a margin > 0 also lists cells within that gap).
    Vectorised over the robots (and the (2k + 1)^2 cells about each, k = ceil((R + margin) / s))."""
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(xs) & np.isfinite(ys)
    if not ok.any():
        return []
    s = grid.cell_size_m
    reach = radius_m + max(0.0, margin_m)
    # Quick reject: the cells under each disc's bounding box (reach about it); only discs whose box
    # meets a blocked or outside cell are looked at closely.
    lo_c, hi_c = np.floor((xs - reach) / s), np.floor((xs + reach) / s)
    lo_r, hi_r = np.floor((ys - reach) / s), np.floor((ys + reach) / s)
    near = ok & ~((lo_c >= 0) & (hi_c < grid.width) & (lo_r >= 0) & (hi_r < grid.height))
    inner = ok & ~near
    if inner.any():
        free = _free_boxes(grid)
        i = np.nonzero(inner)[0]
        c0, r0 = lo_c[i].astype(np.int64), lo_r[i].astype(np.int64)
        c1, r1 = hi_c[i].astype(np.int64) + 1, hi_r[i].astype(np.int64) + 1
        blocked_count = free[r1, c1] - free[r0, c1] - free[r1, c0] + free[r0, c0]
        near[i[blocked_count > 0]] = True
    idx = np.nonzero(near)[0]
    if idx.size == 0:
        return []
    xs, ys = xs[idx], ys[idx]
    k = max(1, int(math.ceil(reach / s)))
    dc, dr = _offsets(k)
    col = np.floor(xs / s).astype(np.int64)[:, None] + dc[None]      # (n, m)
    row = np.floor(ys / s).astype(np.int64)[:, None] + dr[None]
    inside = (col >= 0) & (col < grid.width) & (row >= 0) & (row < grid.height)
    blocked = np.ones(col.shape, dtype=bool)
    blocked[inside] = grid.blocked[row[inside], col[inside]]
    px = np.clip(xs[:, None], col * s, (col + 1) * s)
    py = np.clip(ys[:, None], row * s, (row + 1) * s)
    dist = np.hypot(xs[:, None] - px, ys[:, None] - py)
    depth = radius_m - dist
    hit = blocked & (depth > -margin_m) if margin_m > 0 else blocked & (depth > 0)
    out = []
    for i, j in zip(*np.nonzero(hit)):
        cx, cy = float(px[i, j]), float(py[i, j])
        normal = _unit(xs[i] - cx, ys[i] - cy)
        if normal == (0.0, 0.0):      # the centre inside the cell: out through the nearest face
            c0, r0 = int(col[i, j]), int(row[i, j])
            faces = [(xs[i] - c0 * s, (-1.0, 0.0)), ((c0 + 1) * s - xs[i], (1.0, 0.0)),
                     (ys[i] - r0 * s, (0.0, -1.0)), ((r0 + 1) * s - ys[i], (0.0, 1.0))]
            normal = min(faces)[1]
        out.append(Contact(ContactKind.BOUNDARY if not inside[i, j] else ContactKind.OBSTACLE,
                           int(idx[i]), None, (int(col[i, j]), int(row[i, j])), float(depth[i, j]),
                           (cx, cy), normal))
    return out


def _offsets(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Column and row offsets of the (2k + 1)^2 cells about a cell (cached)."""
    if k not in _OFFSETS:
        span = np.arange(-k, k + 1)
        dc, dr = np.meshgrid(span, span)
        _OFFSETS[k] = (dc.ravel(), dr.ravel())
    return _OFFSETS[k]


_OFFSETS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _free_boxes(grid: Grid) -> np.ndarray:
    """Summed-area table of the grid's blocked cells ((h + 1, w + 1); cached on the grid)."""
    table = getattr(grid, '_blocked_sums', None)
    if table is None or table.shape != (grid.height + 1, grid.width + 1):
        table = np.zeros((grid.height + 1, grid.width + 1), dtype=np.int64)
        table[1:, 1:] = np.cumsum(np.cumsum(grid.blocked, axis=0), axis=1)
        object.__setattr__(grid, '_blocked_sums', table)
    return table


def map_clearance(grid: Grid, x: Sequence[float], y: Sequence[float], radius_m: float,
                  horizon_m: float = 0.5) -> np.ndarray:
    """Per disc, its gap [m] to the nearest blocked cell or the map's edge (negative: overlap),
    capped at ``horizon_m`` (nothing blocked that near)."""
    xs = np.asarray(x, dtype=float)
    out = np.full(xs.shape, float(horizon_m))
    for c in map_contacts(grid, x, y, radius_m, margin_m=horizon_m):
        out[c.robot] = min(out[c.robot], -c.depth_m)
    return out


def robot_contacts(x: Sequence[float], y: Sequence[float], radii_m: Sequence[float] | float,
                   margin_m: float = 0.0,
                   excepted: set[tuple[int, int]] = frozenset()) -> list[Contact]:
    """Every pair (i < j) of discs that overlap deeper than ``-margin_m``, pairs in ``excepted``
    (as (min, max)) left out; one Contact per pair, from robot i's side (normal toward i)."""
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = xs.size
    if n < 2:
        return []
    r = np.broadcast_to(np.asarray(radii_m, dtype=float), (n,))
    dx = xs[:, None] - xs[None]
    dy = ys[:, None] - ys[None]
    dist = np.hypot(dx, dy)
    depth = r[:, None] + r[None] - dist
    hit = (depth > -margin_m) if margin_m > 0 else (depth > 0)
    hit &= np.triu(np.ones((n, n), dtype=bool), 1) & np.isfinite(depth)
    out = []
    for i, j in zip(*np.nonzero(hit)):
        i, j = int(i), int(j)
        if (i, j) in excepted:
            continue
        normal = _unit(float(dx[i, j]), float(dy[i, j]))
        if normal == (0.0, 0.0):
            normal = (1.0, 0.0)
        point = (float(xs[j]) + r[j] * normal[0], float(ys[j]) + r[j] * normal[1])
        out.append(Contact(ContactKind.ROBOT, i, j, None, float(depth[i, j]), point, normal))
    return out


@dataclass(frozen=True)
class Collision:
    """A contact that began (ground truth). Indices are the plant's; ``describe`` names them."""

    t_s: float                        # plant time of the first touch [s]
    kind: ContactKind
    robot: int
    other: int | None = None          # ROBOT: the other robot; DOCKING: the robot the latch faces
    cell: tuple[int, int] | None = None
    point: tuple[float, float] = (0.0, 0.0)   # where the footprints touched (map frame) [m]
    closing_speed_mps: float = 0.0    # speed along the contact normal at impact [m/s]
    depth_m: float = 0.0              # how far the step had gone in before it was cut [m]
    detail: str = ''                  # e.g. the latch's reason for a docking bump
    stopped: bool = True              # the simulator stopped the robots (not: contact_watch's)

    def describe(self, names: Sequence[str]) -> str:
        """The one line the simulators log (``parse_collision_line`` reads it back)."""
        who = names[self.robot]
        at = f'at ({self.point[0]:.3f}, {self.point[1]:.3f}) m, closing at {self.closing_speed_mps:.3f} m/s'
        if self.kind is ContactKind.OBSTACLE:
            what, then = f'ran into blocked cell ({self.cell[0]}, {self.cell[1]})', f'{who} stopped'
        elif self.kind is ContactKind.BOUNDARY:
            what, then = (f'ran into the map boundary (outside cell ({self.cell[0]}, {self.cell[1]}))',
                          f'{who} stopped')
        elif self.kind is ContactKind.ROBOT:
            what, then = (f'and {names[self.other]} touched',
                          'both stopped' if self.stopped else 'not stopped (simulated apart)')
        else:
            what, then = f'bumped {names[self.other]} while docking', 'the latch pushed it back'
        detail = f' ({self.detail})' if self.detail else ''
        return f'{COLLISION_PREFIX}{who} {what} {at}{detail}; {then}'


COLLISION_PREFIX = 'collision: '
_LINE = re.compile(
    r'collision: (?P<robot>\S+) (?:ran into (?:blocked cell \((?P<col>-?\d+), (?P<row>-?\d+)\)'
    r'|(?P<boundary>the map boundary))|and (?P<other>\S+) touched|bumped (?P<docked>\S+) while '
    r'docking) at \((?P<x>[-\d.]+), (?P<y>[-\d.]+)\) m, closing at (?P<speed>[-\d.]+) m/s')


def parse_collision_line(line: str) -> dict | None:
    """The collision a log line reports ({kind, robot, other, cell, x, y, speed}), or None."""
    m = _LINE.search(line)
    if m is None:
        return None
    if m['col'] is not None:
        kind, other, cell = ContactKind.OBSTACLE, None, (int(m['col']), int(m['row']))
    elif m['boundary']:
        kind, other, cell = ContactKind.BOUNDARY, None, None
    elif m['other']:
        kind, other, cell = ContactKind.ROBOT, m['other'], None
    else:
        kind, other, cell = ContactKind.DOCKING, m['docked'], None
    return {'kind': kind, 'robot': m['robot'], 'other': other, 'cell': cell, 'x': float(m['x']),
            'y': float(m['y']), 'speed': float(m['speed']), 'line': line}


@dataclass
class Snapshot:
    """The plant's true poses before a step (``CollisionMonitor.snapshot``)."""

    t_s: float
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray


@dataclass
class CollisionMonitor:
    """Contacts of a ``FleetPlant``'s robots with the map (if given) and each other, and the
    simulator's response to them (module docstring). Call ``snapshot()`` before each plant step and
    ``after_step(snapshot)`` after it (after the latches' update)."""

    plant: object                                  # FleetPlant
    grid: Grid | None = None
    params: RobotParams = DEFAULT_ROBOT
    separation_m: float = 0.02
    touch_m: float = 0.001
    collisions: list[Collision] = field(default_factory=list)
    _ongoing: set = field(default_factory=set)     # Contact.key of contacts not yet separated
    _released: set = field(default_factory=set)    # (i, j) latched pairs not yet separated

    @property
    def radius_m(self) -> float:
        return self.params.footprint_radius_m

    def snapshot(self) -> Snapshot:
        p = self.plant
        return Snapshot(p.time_s, p.x.copy(), p.y.copy(), p.theta.copy())

    # Detection -----------------------------------------------------------------------------------
    def _coupled(self) -> set[tuple[int, int]]:
        return {(min(c.a, c.b), max(c.a, c.b)) for c in self.plant.couplings}

    def contacts(self, x, y, margin_m: float = 0.0, excepted=frozenset()) -> list[Contact]:
        """Map and robot contacts of discs at (x, y), the robot pairs in ``excepted`` left out."""
        out = map_contacts(self.grid, x, y, self.radius_m, margin_m) if self.grid is not None else []
        return out + robot_contacts(x, y, self.radius_m, margin_m, excepted)

    @staticmethod
    def _cell_key(c: Contact) -> tuple:
        return (c.robot, c.cell) if c.other is None else ('robots', c.robot, c.other)

    # The step ------------------------------------------------------------------------------------
    def after_step(self, before: Snapshot, bumps: Sequence[tuple[int, int, object]] = ()) -> list[Collision]:
        """Detect and answer the contacts of the step since ``before``; returns the new collisions.
        ``bumps``: the latches' bumps of this step as (robot_a, robot_b, ContactRecord)."""
        p = self.plant
        coupled = self._coupled()
        self._released |= coupled
        excepted = coupled | self._released
        dt = p.time_s - before.t_s
        post = (p.x.copy(), p.y.copy(), p.theta.copy())
        at_post = self.contacts(post[0], post[1], excepted=excepted)
        # Overlaps that already existed before the step may stay (they must not get deeper).
        baseline = {self._cell_key(c): c.depth_m
                    for c in self.contacts(before.x, before.y, excepted=excepted)} if at_post else {}
        fraction = np.ones(p.n)

        def poses(f):
            return (before.x + f * (post[0] - before.x), before.y + f * (post[1] - before.y))

        def blocking(f, members=None):
            out = []
            for c in self.contacts(*poses(f), excepted=excepted):
                if members is not None and c.robot not in members and c.other not in members:
                    continue
                if c.depth_m > baseline.get(self._cell_key(c), 0.0) + 1e-12:
                    out.append(c)
            return out

        first = blocking(fraction) if at_post else []
        found = list(first)
        for _ in range(p.n + 1 if first else 0):
            current = blocking(fraction)
            if not current:
                break
            for members in _components(current, coupled):
                hi = float(min(fraction[i] for i in members))
                lo = 0.0
                trial = fraction.copy()
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    trial[list(members)] = mid
                    if blocking(trial, members):
                        hi = mid
                    else:
                        lo = mid
                fraction[list(members)] = lo
            found += [c for c in blocking(fraction) if c not in found]
        stopped = [i for i in range(p.n) if fraction[i] < 1.0]
        x_at, y_at = poses(fraction)
        for i in stopped:
            cp = p.coupling_of(i)
            if cp is not None and i == cp.b and cp.a in stopped:
                continue                      # robot_a's placement carries its partner
            theta = before.theta[i] + fraction[i] * wrap_angle(post[2][i] - before.theta[i])
            p.place(i, Pose2D(float(x_at[i]), float(y_at[i]), float(theta)))
        for i in stopped:
            p.halt(i)
        new: list[Collision] = []
        for c in first + [c for c in found if c not in first]:
            if c.key(self._body) in self._ongoing:
                continue
            self._ongoing.add(c.key(self._body))
            new.append(self._collision(c, before, post, fraction, dt))
        for a, b, record in bumps:
            new.append(Collision(record.t_s, ContactKind.DOCKING, b, a,
                                 point=_touch_point(p, b, a, self.radius_m),
                                 closing_speed_mps=float(record.closing_speed_mps),
                                 depth_m=max(0.0, -float(record.errors.gap_m)), detail=record.reason))
        self._forget_separated(excepted)
        self.collisions += new
        return new

    def _collision(self, c: Contact, before: Snapshot, post, fraction, dt: float) -> Collision:
        p = self.plant
        i = c.robot
        vi = _velocity(before, post, i, dt)
        if c.kind is ContactKind.ROBOT:
            vj = _velocity(before, post, c.other, dt)
            rel = (vi[0] - vj[0], vi[1] - vj[1])
            point = _touch_point(p, i, c.other, self.radius_m)
        else:
            rel = vi
            point = _nearest_point(self.grid, c.cell, float(p.x[i]), float(p.y[i]))
        closing = max(0.0, -(rel[0] * c.normal[0] + rel[1] * c.normal[1]))
        f = float(min(fraction[i], fraction[c.other] if c.other is not None else 1.0))
        return Collision(before.t_s + f * dt, c.kind, i, c.other, c.cell, point, closing, c.depth_m)

    def _forget_separated(self, excepted) -> None:
        if not (self._ongoing or self._released):
            return
        p = self.plant
        gaps = self.contacts(p.x, p.y, margin_m=self.separation_m)
        near = {c.key(self._body) for c in gaps}
        self._ongoing &= near
        near_pairs = {(c.robot, c.other) for c in gaps if c.other is not None}
        self._released = {pair for pair in self._released
                          if pair in self._coupled() or pair in near_pairs}

    def _body(self, index: int) -> int:
        """A latched pair's members are one body (robot_a's index)."""
        c = self.plant.coupling_of(index)
        return index if c is None else c.a

    # Commands ------------------------------------------------------------------------------------
    def touching(self, index: int) -> list[Contact]:
        """The contacts robot ``index`` is in or within ``touch_m`` of (not the excepted ones)."""
        p = self.plant
        excepted = self._coupled() | self._released
        return [c if c.robot == index else _flip(c)
                for c in self.contacts(p.x, p.y, margin_m=self.touch_m, excepted=excepted)
                if index in (c.robot, c.other)]

    def allows(self, index: int, wheel_speeds_rad_s: Sequence[float]) -> bool:
        """False when these wheel speeds would push robot ``index``'s footprint further into what it
        touches (its translation has a component against a contact normal)."""
        if not self._ongoing:
            return True
        vx, vy, _ = forward_kinematics(wheel_speeds_rad_s, self.params)
        th = float(self.plant.theta[index])
        c, s = math.cos(th), math.sin(th)
        v = (c * vx - s * vy, s * vx + c * vy)
        return all(v[0] * t.normal[0] + v[1] * t.normal[1] >= -1e-9 for t in self.touching(index))

    def gate(self, index: int, wheel_speeds_rad_s: Sequence[float]) -> np.ndarray:
        """The wheel speeds to command: these, or zeros when ``allows`` says no."""
        w = np.asarray(wheel_speeds_rad_s, dtype=float)
        return w if self.allows(index, w) else np.zeros(3)


def _flip(c: Contact) -> Contact:
    """A robot-robot contact seen from the other robot."""
    return Contact(c.kind, c.other, c.robot, None, c.depth_m, c.point, (-c.normal[0], -c.normal[1]))


def _components(contacts: list[Contact], coupled=frozenset()) -> list[set[int]]:
    """The robots of ``contacts`` grouped by robot-robot contact and latched pair (union-find): each
    group is cut back together."""
    parent: dict[int, int] = {}

    def find(i):
        parent.setdefault(i, i)
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    for c in contacts:
        find(c.robot)
        if c.other is not None:
            parent[find(c.robot)] = find(c.other)
    for a, b in coupled:
        if a in parent or b in parent:
            parent[find(a)] = find(b)
    groups: dict[int, set[int]] = {}
    for i in list(parent):
        groups.setdefault(find(i), set()).add(i)
    return list(groups.values())


def _velocity(before: Snapshot, post, i: int, dt: float) -> tuple[float, float]:
    if dt <= 0:
        return (0.0, 0.0)
    return ((post[0][i] - before.x[i]) / dt, (post[1][i] - before.y[i]) / dt)


def _touch_point(plant, i: int, j: int, radius_m: float) -> tuple[float, float]:
    ux, uy = _unit(float(plant.x[j] - plant.x[i]), float(plant.y[j] - plant.y[i]))
    return (float(plant.x[i]) + radius_m * ux, float(plant.y[i]) + radius_m * uy)


def _nearest_point(grid: Grid, cell: tuple[int, int], x: float, y: float) -> tuple[float, float]:
    s = grid.cell_size_m
    return (min(max(x, cell[0] * s), (cell[0] + 1) * s), min(max(y, cell[1] * s), (cell[1] + 1) * s))
