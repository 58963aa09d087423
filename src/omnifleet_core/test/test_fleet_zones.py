"""The cells a robot's body takes and the zone a dock sweeps (omnifleet_core.fleet.zones)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from omnifleet_core.fleet.zones import (BODY_CLEARANCE_M, body_cells, disc_cells, dock_zone,
                                        intruders, latched_pair_cells, nearest_reachable_spare,
                                        path_cells, swept_cells)
from omnifleet_core.planning import DistanceCache, Grid, parse_movingai_map

GRID = Grid(np.zeros((13, 25), dtype=bool), cell_size_m=0.5)
R = 0.15


def centre(col, row):
    return (col + 0.5) * 0.5, (row + 0.5) * 0.5


def test_a_robot_at_its_cell_centre_takes_that_cell_only():
    assert body_cells(GRID, *centre(8, 8), R) == [(8, 8)]


def test_a_robot_off_its_cell_centre_takes_the_neighbour_it_overlaps():
    # stopped on the edge between (8, 8) and (9, 8): a robot planned into either would touch it
    x, y = centre(8, 8)
    assert body_cells(GRID, x + 0.25, y, R) == [(8, 8), (9, 8)]
    # 0.15 m off towards a corner, with the clearance: four cells
    assert body_cells(GRID, x + 0.15, y + 0.15, R) == [(8, 8), (9, 8), (8, 9), (9, 9)]
    # within the clearance of the centre: still its own cell
    assert body_cells(GRID, x + 0.25 - R - BODY_CLEARANCE_M - 0.01, y, R) == [(8, 8)]


def test_a_dock_zone_is_the_line_robot_b_sweeps_to_robot_a_and_the_latched_pairs_cells():
    a, b = centre(8, 8), centre(10, 8)
    # The latched pair is planned at robot_a's cell's centre and covers (7, 8) too: a robot there
    # would wall in the pair's carry (the 20-robot shift: robot4 at its pick-up beside robot_a).
    assert latched_pair_cells(GRID, a, b, R) == [(7, 8), (8, 8), (9, 8)]
    assert dock_zone(GRID, a, b, R) == [(7, 8), (8, 8), (9, 8), (10, 8)]
    assert latched_pair_cells(GRID, a, a, R) == [] and latched_pair_cells(GRID, (-5, 0), b, R) == []
    # a diagonal approach sweeps the cells along the diagonal, not the whole box
    zone = dock_zone(GRID, centre(0, 0), centre(3, 3), R)
    assert {(0, 0), (1, 1), (2, 2), (3, 3)} <= set(zone) and (3, 0) not in zone and (0, 3) not in zone


def test_an_undock_zone_reaches_past_robot_b():
    a = centre(8, 8)
    b = (a[0] + 0.30, a[1])                      # docked: 0.30 m apart
    assert dock_zone(GRID, a, b, R, undock=True) == [(8, 8), (9, 8)]
    far = (a[0] + 0.40, a[1])                    # robot_b's retreat reaches the next cell
    assert (10, 8) not in dock_zone(GRID, a, far, R)
    assert (10, 8) in dock_zone(GRID, a, far, R, undock=True)


def test_cells_off_the_map_are_left_out_and_hostile_values_give_no_cells():
    assert swept_cells(GRID, (0.1, 0.1), (0.1, 0.1), 0.3) == [(0, 0)]
    assert disc_cells(GRID, math.nan, 1.0, R) == []
    # a segment to 1e308 m sweeps what its part on the map sweeps (not nothing: that would say
    # "free")
    assert swept_cells(GRID, (1.0, 1.0), (1e308, 1.0), R) == swept_cells(GRID, (1.0, 1.0),
                                                                          (13.0, 1.0), R)
    assert swept_cells(GRID, (1.0, 1.0), (math.inf, 1.0), R) == []
    assert disc_cells(GRID, -5.0, -5.0, R) == []


def test_intruders_name_each_robot_and_the_cells_it_takes():
    zone = [(8, 8), (9, 8), (10, 8)]
    bodies = {'robot5': [(8, 8)], 'robot6': [(9, 8)], 'robot2': [(10, 8)], 'robot7': [(3, 3)]}
    assert intruders(zone, bodies, exclude=('robot5', 'robot2')) == {'robot6': [(9, 8)]}


@pytest.mark.parametrize('dx, dy', [(0.0, 0.0), (0.1, 0.0), (0.2, 0.2), (-0.24, 0.11)])
def test_every_cell_a_robot_overlaps_is_among_its_body_cells(dx, dy):
    """Brute force: points of the robot's disc, sampled, all lie in the cells it is said to take."""
    x, y = centre(8, 8)
    x, y = x + dx, y + dy
    cells = set(body_cells(GRID, x, y, R))
    for k in range(72):
        for rr in (0.5 * R, 0.99 * R):
            px, py = x + rr * math.cos(k * math.pi / 36), y + rr * math.sin(k * math.pi / 36)
            assert GRID.world_to_cell(px, py) in cells, (px, py, cells)


def test_the_path_cells_of_a_move_are_one_shortest_path_and_a_pairs_are_widened():
    # racks on row 1 except at columns 0 and 4: from (1, 0) to (1, 2) the way is round column 0
    grid = parse_movingai_map('type octile\nheight 3\nwidth 5\nmap\n.....\n.@@@.\n.....\n')
    cache = DistanceCache(grid)
    assert path_cells(grid, cache, (1, 0), (1, 2)) == {(1, 0), (0, 0), (0, 1), (0, 2), (1, 2)}
    assert path_cells(grid, cache, (3, 2), (3, 2)) == {(3, 2)}
    wide = path_cells(grid, cache, (0, 2), (4, 2), axis=(0, 1))   # a pair across the bottom aisle
    assert {(c, 2) for c in range(5)} | {(c, 1) for c in range(5)} | {(c, 3) for c in range(5)} == wide
    assert path_cells(grid, cache, (9, 9), (1, 2)) == set()          # off the map
    walled = parse_movingai_map('type octile\nheight 3\nwidth 3\nmap\n...\n@@@\n...\n')
    assert path_cells(walled, DistanceCache(walled), (0, 0), (0, 2)) == set()   # unreachable


def test_the_nearest_reachable_spare_cell_is_not_behind_the_robots_around():
    start = (5, 5)
    walls = {(4, 5), (6, 5), (5, 4)}          # robots left, right and below: only up is open
    assert nearest_reachable_spare(GRID, start, used={start}, walls=walls) == (5, 6)
    walls.add((5, 6))                         # walled in: nowhere to go
    assert nearest_reachable_spare(GRID, start, used={start}, walls=walls) is None
    # Behind a used cell (a robot's goal) the search goes on.
    assert nearest_reachable_spare(GRID, start, used={start, (5, 6)}, walls=walls - {(5, 6)}) \
        in {(4, 6), (6, 6), (5, 7)}
