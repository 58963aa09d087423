"""Coupled pairs in the fleet's plans (fleet/pairs.py): the cells a pair covers, where it fits, and
missions of pairs and single robots planned without any robot entering a cell the pair covers."""
from __future__ import annotations

import math

import pytest

from omnifleet_core.docking import CoupledBody, DockGeometry, DockMode
from omnifleet_core.fleet import FleetExecution, grid_planner
from omnifleet_core.fleet.pairs import FootprintPlanner, PairFootprint, covered, pair_cells, pair_fits
from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.geometry import Pose2D
from omnifleet_core.planning import PlanningError, load_map
from omnifleet_core.robot import DEFAULT_ROBOT

R = DEFAULT_ROBOT.footprint_radius_m


def _lateral_offsets(heading: float):
    body = CoupledBody.docked(DockGeometry(DockMode.LATERAL))
    return pair_cells([body.offset_a, body.offset_b], R, [heading], 0.5)


def test_a_lateral_pair_covers_its_cell_and_the_two_along_its_long_axis():
    # Heading -90 deg: robot_b (+y of robot_a) lies toward +x in the map; the pair spans 0.6 m in x.
    assert _lateral_offsets(-math.pi / 2) == {(-1, 0), (0, 0), (1, 0)}
    assert _lateral_offsets(0.0) == {(0, -1), (0, 0), (0, 1)}
    # Turned 45 deg each member reaches into two edge neighbours (not the corners: 0.20 m away).
    assert _lateral_offsets(math.pi / 4) == {(0, 0), (-1, 0), (0, 1), (1, 0), (0, -1)}


def test_the_pair_fits_along_aisles_on_its_axis_only():
    grid = load_map(DEFAULT_MAP, cell_size_m=0.5)
    fits = pair_fits(grid, _lateral_offsets(-math.pi / 2))
    assert not fits.blocked[4, 5] and not fits.blocked[4, 12]     # along the aisle of row 4
    assert fits.blocked[3, 5]                                      # column 5's aisle: racks beside
    assert fits.blocked[4, 0]                                      # its end would leave the map


def _mission(goals_by_name, poses_by_name, offsets):
    grid = load_map(DEFAULT_MAP, cell_size_m=0.5)
    fits = grid.inflated(R)
    planner = FootprintPlanner(fits, grid, lambda g: grid_planner(g, 'auto', 5.0),
                               [PairFootprint('robot1_robot2', offsets)])
    names = list(goals_by_name)
    ex = FleetExecution(fits, names, [goals_by_name[n] for n in names],
                        [poses_by_name[n] for n in names], planner)
    return ex, ex.plan(0.0)


def test_single_robots_keep_out_of_every_cell_the_pair_covers():
    offsets = _lateral_offsets(-math.pi / 2)
    ex, error = _mission({'robot1_robot2': Pose2D(5.75, 2.25, -math.pi / 2),
                          'robot3': Pose2D(0.25, 3.25, 0.0), 'robot4': Pose2D(7.25, 1.25, 0.0)},
                         {'robot1_robot2': Pose2D(2.75, 2.25, -math.pi / 2),
                          'robot3': Pose2D(0.25, 1.25, 0.0), 'robot4': Pose2D(7.25, 3.25, 0.0)},
                         offsets)
    assert error == ''
    pair, r3, r4 = ex.paths
    assert pair[0] == (5, 4) and pair[-1] == (11, 4)
    assert all(c[1] == 4 for c in pair)                         # along its aisle
    swept = {c for cell in pair for c in covered(cell, offsets)}
    assert swept == {(c, 4) for c in range(4, 13)}
    for path in (r3, r4):
        assert not swept & set(path)
    # robot4 had to cross row 4 between its racks: not through cells 4..12, so via column 15.
    assert (15, 4) in r4 or (0, 4) in r4 or (20, 4) in r4


def test_a_robot_standing_in_the_pairs_way_is_named():
    offsets = _lateral_offsets(-math.pi / 2)
    ex, error = _mission({'robot1_robot2': Pose2D(5.75, 2.25, -math.pi / 2),
                          'robot3': Pose2D(4.75, 2.25, 0.0)},
                         {'robot1_robot2': Pose2D(2.75, 2.25, -math.pi / 2),
                          'robot3': Pose2D(0.25, 1.25, 0.0)}, offsets)
    assert 'robot3' in error and 'robot1_robot2' in error
    with pytest.raises(PlanningError, match='does not fit'):
        planner = FootprintPlanner(load_map(DEFAULT_MAP).inflated(R), load_map(DEFAULT_MAP),
                                   lambda g: grid_planner(g), [PairFootprint('p', offsets)])
        planner.bind_agents(['p'])
        planner([(5, 4)], [(7, 5)], set())                     # row 5 is a rack row
