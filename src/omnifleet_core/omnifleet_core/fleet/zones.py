"""The cells a robot's body takes, and the zone a dock or an undock sweeps (pure Python, no ROS).

The fleet plans on cells, but a robot is a disc: away from its cell's centre (stopped mid-move, or
where an undock left it) it overlaps the neighbouring cells too, and a robot planned into one of
those would touch it. And a dock or an undock moves robot_b along the line between the two robots,
outside any fleet plan: the cells that line sweeps must be free of every other robot for as long as
it lasts. Both are answered here, on the map frame [m] and the grid's cells (col, row).
"""
from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence

from omnifleet_core.planning import Grid

Cell = tuple[int, int]

# Clearance added to a robot's radius when the cells it takes are counted [m]: the tracker's error
# around a planned path is a few mm, so 5 cm keeps a neighbour from touching it.
BODY_CLEARANCE_M = 0.05
# How far past robot_b's position an undock may carry it [m] (its retreat: DockGeometry's 0.15 m
# standoff, with margin).
UNDOCK_REACH_M = 0.20


def disc_cells(grid: Grid, x_m: float, y_m: float, radius_m: float) -> list[Cell]:
    """The cells of ``grid`` that a disc of ``radius_m`` centred at (x_m, y_m) overlaps (a cell whose
    edge the disc only touches is not counted); cells outside the map are left out."""
    return swept_cells(grid, (x_m, y_m), (x_m, y_m), radius_m)


def swept_cells(grid: Grid, start: Sequence[float], end: Sequence[float], radius_m: float,
                beyond_m: float = 0.0) -> list[Cell]:
    """The cells a disc of ``radius_m`` overlaps anywhere on the segment from ``start`` to ``end``
    (x, y [m]), extended ``beyond_m`` past ``end`` (away from ``start``), sorted."""
    (x0, y0), (x1, y1) = (float(start[0]), float(start[1])), (float(end[0]), float(end[1]))
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1, radius_m, beyond_m)):
        return []
    length = math.hypot(x1 - x0, y1 - y0)
    if not math.isfinite(length):
        return []
    if beyond_m > 0.0 and length > 0.0:
        x1 += (x1 - x0) / length * beyond_m
        y1 += (y1 - y0) / length * beyond_m
    s = grid.cell_size_m
    r = radius_m - 1e-9
    clipped = _clip(x0, y0, x1, y1, -r, -r, grid.width * s + r, grid.height * s + r)
    if clipped is None:
        return []
    x0, y0, x1, y1 = clipped       # on the map: the distances below keep their precision
    out = []
    def span(lo, hi, cells):        # the grid's columns (rows) a coordinate range may touch
        lo, hi = max(lo - r, 0.0), min(hi + r, cells * s)
        return (math.floor(lo / s), min(math.floor(hi / s), cells - 1)) if lo <= hi else (0, -1)

    lo_c, hi_c = span(min(x0, x1), max(x0, x1), grid.width)
    lo_r, hi_r = span(min(y0, y1), max(y0, y1), grid.height)
    for row in range(lo_r, hi_r + 1):
        for col in range(lo_c, hi_c + 1):
            if _segment_to_box(x0, y0, x1, y1, col * s, row * s, (col + 1) * s, (row + 1) * s) < r:
                out.append((col, row))
    return out


def _clip(x0, y0, x1, y1, bx0, by0, bx1, by1):
    """The part of the segment inside the box (Liang-Barsky), or None."""
    t0, t1 = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for p, q in ((-dx, x0 - bx0), (dx, bx1 - x0), (-dy, y0 - by0), (dy, by1 - y0)):
        if p == 0.0:
            if q < 0.0:
                return None
            continue
        t = q / p
        if p < 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    return x0 + t0 * dx, y0 + t0 * dy, x0 + t1 * dx, y0 + t1 * dy


def _segment_to_box(x0, y0, x1, y1, bx0, by0, bx1, by1) -> float:
    """Distance [m] from the segment (x0, y0)-(x1, y1) to the axis-aligned box; 0 if they meet."""
    def point_to_box(px, py):
        return math.hypot(px - min(max(px, bx0), bx1), py - min(max(py, by0), by1))

    # The distance along the segment is convex: a ternary search finds its minimum.
    lo, hi = 0.0, 1.0
    for _ in range(40):
        a, b = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        if (point_to_box(x0 + a * (x1 - x0), y0 + a * (y1 - y0))
                <= point_to_box(x0 + b * (x1 - x0), y0 + b * (y1 - y0))):
            hi = b
        else:
            lo = a
    t = 0.5 * (lo + hi)
    return point_to_box(x0 + t * (x1 - x0), y0 + t * (y1 - y0))


def body_cells(grid: Grid, x_m: float, y_m: float, radius_m: float) -> list[Cell]:
    """The cells a standing robot (radius ``radius_m``) takes, with :data:`BODY_CLEARANCE_M`; at
    least the cell it stands in."""
    cells = disc_cells(grid, x_m, y_m, radius_m + BODY_CLEARANCE_M)
    try:
        own = grid.world_to_cell(x_m, y_m)
    except ValueError:
        return cells
    return cells if own in cells else sorted(cells + [own])


def dock_zone(grid: Grid, a_xy: Sequence[float], b_xy: Sequence[float], radius_m: float,
              undock: bool = False) -> list[Cell]:
    """The cells a dock of robot_b (at ``b_xy``) to robot_a (at ``a_xy``) needs free of other
    robots: robot_b's body swept from where it stands to robot_a, and the cells the pair covers
    once latched (see latched_pair_cells); for an undock (``undock``), robot_b's body swept on past
    its position by :data:`UNDOCK_REACH_M`, where its retreat takes it."""
    swept = swept_cells(grid, a_xy, b_xy, radius_m + BODY_CLEARANCE_M,
                        beyond_m=UNDOCK_REACH_M if undock else 0.0)
    if undock:
        return swept
    return sorted(set(swept).union(latched_pair_cells(grid, a_xy, b_xy, radius_m)))


def latched_pair_cells(grid: Grid, a_xy: Sequence[float], b_xy: Sequence[float],
                       radius_m: float) -> list[Cell]:
    """The cells the pair of robot_a (at ``a_xy``, which a dock does not move) and robot_b (coming
    from ``b_xy``) covers once latched (the two discs of ``radius_m`` touching), as the fleet plans
    a pair (fleet/pairs.py): its reference point, midway between the two, at its cell's centre.
    On the 0.5 m grid that is robot_a's cell and one neighbour on each side along the pair's axis:
    a robot standing on the far side of robot_a would wall in the pair's carry. [] if the two
    positions coincide or robot_a is off the map."""
    (ax, ay), (bx, by) = (float(a_xy[0]), float(a_xy[1])), (float(b_xy[0]), float(b_xy[1]))
    length = math.hypot(bx - ax, by - ay)
    if not (math.isfinite(length) and length > 0.0 and math.isfinite(radius_m)):
        return []
    ux, uy = (bx - ax) / length, (by - ay) / length
    try:
        ref = grid.world_to_cell(ax + radius_m * ux, ay + radius_m * uy)
    except ValueError:
        return []
    cx, cy = grid.cell_to_world(ref)
    return swept_cells(grid, (cx - radius_m * ux, cy - radius_m * uy),
                       (cx + radius_m * ux, cy + radius_m * uy), radius_m)


def intruders(zone: Iterable[Cell], bodies: Mapping[str, Iterable[Cell]],
              exclude: Iterable[str] = ()) -> dict[str, list[Cell]]:
    """{robot: the cells of ``zone`` it takes} for each robot of ``bodies`` ({robot: cells}) that
    takes any, but those in ``exclude``."""
    zone, skip = set(zone), set(exclude)
    out = {}
    for name, cells in bodies.items():
        hit = sorted(zone.intersection(cells))
        if hit and name not in skip:
            out[name] = hit
    return out


def path_cells(grid: Grid, cache, start: Cell, goal: Cell, axis: Cell = (0, 0)) -> set[Cell]:
    """The cells of one shortest path on ``grid`` from ``start`` to ``goal`` (``cache``: a
    DistanceCache of ``grid``), each with its neighbours at +-``axis`` (a (dcol, drow) step: a pair's
    long axis; (0, 0) for one robot). Empty when either cell is off the grid or the goal is
    unreachable; the cells up to where the path ends otherwise."""
    if not (grid.in_bounds(start) and grid.in_bounds(goal)):
        return set()
    table = cache.to(goal)
    if table[grid.index(start)] < 0:
        return set()
    cell, swept = start, set()
    while True:
        swept.update({cell, (cell[0] + axis[0], cell[1] + axis[1]), (cell[0] - axis[0], cell[1] - axis[1])})
        d = table[grid.index(cell)]
        if d <= 0:
            return swept
        nxt = [(cell[0] + dc, cell[1] + dr) for dc, dr in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        nxt = [c for c in nxt if grid.in_bounds(c) and table[grid.index(c)] == d - 1]
        if not nxt:
            return swept
        cell = nxt[0]


def nearest_reachable_spare(grid: Grid, start: Cell, used: set, walls: set) -> Cell | None:
    """The nearest free cell of ``grid`` a robot in ``start`` can drive to without entering a cell
    of ``walls`` (the bodies of the robots standing around it) and that is not in ``used``; None if
    there is none. 4-connected breadth-first search: a spare cell behind other robots would be no
    use to a robot walled in by them (its move there fails, and is sent again for ever)."""
    found = spare_route(grid, start, used, walls)
    return found[-1] if found else None


def spare_route(grid: Grid, start: Cell, used: set, walls: set) -> list[Cell]:
    """The cells from ``start`` to the nearest reachable spare cell (see nearest_reachable_spare),
    both ends included, on one shortest 4-connected route around ``walls``; [] if there is none."""
    if not grid.in_bounds(start):
        return []
    came_from, frontier = {start: start}, [start]
    while frontier:
        nxt = []
        for here in frontier:
            col, row = here
            for cell in ((col + 1, row), (col - 1, row), (col, row + 1), (col, row - 1)):
                if cell in came_from or cell in walls or not grid.is_free(cell):
                    continue
                came_from[cell] = here
                if cell not in used:
                    route = [cell]
                    while route[-1] != start:
                        route.append(came_from[route[-1]])
                    return route[::-1]
                nxt.append(cell)
        frontier = nxt
    return []
