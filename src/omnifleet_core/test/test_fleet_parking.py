"""Parking: robots an undock left off their cells' centres go back there one at a time, the one whose
centre is clear first (omnifleet_core.fleet.parking)."""
from __future__ import annotations

import math

import numpy as np

from omnifleet_core.fleet.parking import ATTEMPTS, GIVE_UP_S, RETRY_S, Parking
from omnifleet_core.planning.grid import Grid

GRID = Grid(np.zeros((20, 25), dtype=bool), cell_size_m=0.5)


def centre_of(xy):
    return GRID.cell_to_world(GRID.world_to_cell(*xy))


def ready(_name):
    return True


# The 20-robot shift's pair: its centre had stood on the drop-off cell's centre x 8.25 m; robot6
# (robot_b) separated outward to 8.55, robot17 (robot_a) at 8.10. A neighbour idle at 9.75.
POSES = {'robot17': (8.10, 6.25), 'robot6': (8.55, 6.25), 'robot3': (9.75, 6.25)}


def test_robot_b_goes_first_then_robot_a_and_both_end_released():
    park = Parking(0.15)
    park.add(['robot17', 'robot6'], 0.0)            # in either order: robot_a's centre is not clear
    assert park.holds('robot17') and park.holds('robot6') and not park.holds('robot3')
    name, centre = park.next(0.0, POSES, centre_of, ready)
    assert name == 'robot6' and centre == (8.75, 6.25)
    assert park.next(0.1, POSES, centre_of, ready) is None      # one in flight at a time
    assert park.ended('robot6', True, '', 5.0) == 'robot6 parked at its cell\'s centre'
    assert not park.holds('robot6')
    moved = dict(POSES, robot6=(8.75, 6.25))
    assert park.next(5.0, moved, centre_of, ready) == ('robot17', (8.25, 6.25))
    park.ended('robot17', True, '', 9.0)
    assert not park.waiting


def test_no_move_while_the_centre_is_not_clear():
    park = Parking(0.15)
    park.add(['robot17'], 0.0)
    assert park.next(0.0, POSES, centre_of, ready) is None   # robot6 at 8.55: 0.30 m from 8.25
    assert park.holds('robot17')


def test_a_robot_at_its_centre_is_released_without_a_move():
    park = Parking(0.15)
    park.add(['robot3'], 0.0)
    assert park.next(0.0, {'robot3': (9.76, 6.24)}, centre_of, ready) is None
    assert not park.holds('robot3')


def test_a_robot_not_ready_waits():
    park = Parking(0.15)
    park.add(['robot6'], 0.0)
    assert park.next(0.0, POSES, centre_of, lambda n: False) is None
    assert park.next(0.0, {}, centre_of, ready) is None        # no pose yet
    assert park.next(0.0, POSES, centre_of, ready)[0] == 'robot6'


def test_a_failed_move_is_retried_after_a_while_and_given_up_after_its_attempts():
    park = Parking(0.15)
    park.add(['robot6'], 0.0)
    now = 0.0
    for attempt in range(1, ATTEMPTS + 1):
        assert park.next(now, POSES, centre_of, ready)[0] == 'robot6'
        line = park.ended('robot6', False, 'no path', now)
        wait = RETRY_S * attempt                 # the back-off grows with the failures
        assert line == f'robot6: park move {attempt} failed (no path); again in {wait:.0f} s'
        assert park.next(now + wait - 0.1, POSES, centre_of, ready) is None
        now += wait
    lines = park.expired(min(now, GIVE_UP_S - 1))
    assert len(lines) == 1 and lines[0].startswith(f'robot6 stays off its cell\'s centre: {ATTEMPTS}')
    assert not park.holds('robot6')


def test_a_robot_that_never_gets_a_clear_centre_is_given_up_after_a_minute():
    park = Parking(0.15)
    park.add(['robot17'], 0.0)
    assert park.expired(GIVE_UP_S - 1) == []
    assert park.expired(GIVE_UP_S) and not park.holds('robot17')


def test_the_gap_is_two_footprints_and_the_clearance():
    park = Parking(0.15)
    # robot6's centre 8.75; another robot 0.34 m away blocks it, 0.36 m away does not.
    for other_x, goes in ((8.75 - 0.34, False), (8.75 - 0.36, True)):
        p = Parking(0.15)
        p.add(['robot6'], 0.0)
        got = p.next(0.0, {'robot6': (8.55, 6.25), 'x': (other_x, 6.25)}, centre_of, ready)
        assert (got is not None) is goes, other_x
    assert math.isclose(park.min_gap_m, 0.35)
