"""Who moves where so that a task's step gets its room (omnifleet_core.fleet.clearance), on the
warehouse map, in the jam of a 20-robot shift: row 10 is a one-cell aisle between racks, open to
the cross aisles at columns 0, 5, 10, 15, 20 and 24."""
from __future__ import annotations

from omnifleet_core.fleet.clearance import Role, Standing, clearance
from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.fleet.zones import path_cells
from omnifleet_core.planning import DistanceCache, load_map
from omnifleet_core.robot import DEFAULT_ROBOT

MAP = load_map(DEFAULT_MAP, cell_size_m=0.5)
FITS = MAP.inflated(DEFAULT_ROBOT.footprint_radius_m)
CACHE = DistanceCache(FITS)


def standing(**robots) -> dict:
    """{name: Standing} from name=(col, row, role), each robot on its cell's centre."""
    return {n: Standing((c, r), frozenset({(c, r)}), role) for n, (c, r, role) in robots.items()}


# The jam: a docked pair (robot6, robot5) waits for its carry east along row 10; robot4 and robot7
# are held up between the steps of their tasks; robot10 and robot16 are staged for their dock, two
# cells apart, robot7 between them.
JAM = standing(robot6=(1, 10, Role.FIXED), robot5=(2, 10, Role.FIXED), robot4=(4, 10, Role.ASIDE),
               robot10=(5, 10, Role.ALONG), robot7=(6, 10, Role.ASIDE),
               robot16=(7, 10, Role.ALONG))
STANDING_CELLS = {r.cell for r in JAM.values()}


def test_a_robot_in_the_way_goes_to_the_nearest_spare_cell_it_can_reach():
    robots = standing(robot1=(12, 10, Role.ASIDE), robot2=(10, 10, Role.FIXED))
    out = clearance(FITS, {(11, 10), (12, 10), (13, 10)}, robots, used={(10, 10), (12, 10)})
    assert out.aside == {'robot1': (14, 10)} and out.along == []


def test_a_walled_in_robot_leaves_with_the_staged_robot_on_its_route_taken_along():
    # robot16 docks to robot10: robot7 stands in the dock zone, and its only ways out are the
    # cells of the two staged robots. robot10 steps out of the cross aisle at column 5 and back.
    out = clearance(FITS, {(5, 10), (6, 10), (7, 10)}, JAM, used=STANDING_CELLS,
                    exclude=('robot10', 'robot16'))
    assert out.aside == {'robot7': (8, 10)}       # the nearest: past robot16
    assert out.along == ['robot16']
    # With (8, 10) used, the nearest is up the cross aisle past robot10.
    out = clearance(FITS, {(5, 10), (6, 10), (7, 10)}, JAM, used=STANDING_CELLS | {(8, 10)},
                    exclude=('robot10', 'robot16'))
    assert out.aside == {'robot7': (5, 11)} and out.along == ['robot10']


def test_a_walled_in_move_takes_the_staged_robots_on_its_path_along():
    # robot7's own move to (2, 12) passes robot10's cell.
    swept = path_cells(FITS, CACHE, (6, 10), (2, 12))
    out = clearance(FITS, swept, JAM, used=STANDING_CELLS, exclude=('robot7',), joint=True)
    assert out.aside == {} and out.along == ['robot10']
    # robot4's to (14, 4) runs east along row 10 through robot7, held up (sent aside first, with a
    # staged robot on its route along; robot4's move then takes the staged ones on its path).
    swept = path_cells(FITS, CACHE, (4, 10), (14, 4))
    assert {(5, 10), (6, 10), (7, 10)} <= swept
    out = clearance(FITS, swept, JAM, used=STANDING_CELLS, exclude=('robot4',), joint=True)
    assert list(out.aside) == ['robot7'] and len(out.along) == 1
    # Not a joint move (a dock, a carry): a staged robot is not taken along for the swept cells.
    swept = path_cells(FITS, CACHE, (6, 10), (2, 12))
    assert not clearance(FITS, swept, JAM, used=STANDING_CELLS, exclude=('robot7',))


def test_fixed_robots_are_walls_and_never_come_along():
    # The docked pair's carry east: robot4 is walled in by the pair (fixed) and robot10 (along);
    # around the fixed bodies it leaves through robot10's cell, robot10 coming along.
    swept = {(c, 10) for c in range(0, 19)}
    out = clearance(FITS, swept, JAM, used=STANDING_CELLS, exclude=('robot6', 'robot5'))
    assert out.aside['robot4'] in {(5, 9), (5, 11)}
    assert 'robot6' not in out.along and 'robot5' not in out.along
    assert set(out.along) <= {'robot10', 'robot16'} and 'robot10' in out.along
    # Every robot is fixed: nobody moves, nothing is sent.
    frozen = {n: Standing(r.cell, r.body, Role.FIXED) for n, r in JAM.items()}
    assert not clearance(FITS, swept, frozen, used=STANDING_CELLS)


def test_no_spare_cell_at_all_sends_nobody():
    robots = standing(robot1=(0, 0, Role.ASIDE))
    everything = {(c, r) for c in range(MAP.width) for r in range(MAP.height)}
    assert not clearance(FITS, {(0, 0)}, robots, used=everything)
