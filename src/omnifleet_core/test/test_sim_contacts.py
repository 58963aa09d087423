"""Contacts in the simulated world (omnifleet_core/sim/contacts.py): exact geometry, the monitor's
response on a FleetPlant (stop at first touch, one collision per contact, motion away obeyed), docking
inside and outside the latch's capture envelope, and a brute-force check of the geometry."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from omnifleet_core.docking import DockGeometry, DockMode, LatchEvent, SimulatedLatch
from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.planning.grid import Grid, load_map
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim import FleetPlant
from omnifleet_core.sim.contacts import (CollisionMonitor, ContactKind, map_clearance, map_contacts,
                                         parse_collision_line, robot_contacts)

R = DEFAULT_ROBOT.footprint_radius_m          # 0.15 m
MM = 1e-3
WAREHOUSE = load_map(DEFAULT_MAP)             # 0.5 m cells; row 1 holds racks in columns 1-4


def one(grid, x, y):
    return map_contacts(grid, [x], [y], R)


# Exact geometry ---------------------------------------------------------------------------------
def test_a_robot_just_touching_a_rack_cell_is_in_contact_and_just_clear_is_not():
    # Rack cell (1, 1) spans y in [0.5, 1.0]; a robot below it at y = 0.5 - R -+ 1 mm.
    [c] = one(WAREHOUSE, 0.75, 0.5 - R + MM)
    assert c.kind is ContactKind.OBSTACLE and c.cell == (1, 1) and c.robot == 0
    assert c.depth_m == pytest.approx(MM, abs=1e-12)
    assert c.point == pytest.approx((0.75, 0.5)) and c.normal == pytest.approx((0.0, -1.0))
    assert one(WAREHOUSE, 0.75, 0.5 - R - MM) == []
    assert one(WAREHOUSE, 0.75, 0.5 - R - 1e-9) == []        # touching within a nanometre: no overlap
    assert one(WAREHOUSE, 0.75, 0.25) == []                   # a cell centre of the aisle: 10 cm clear


def test_a_rack_corner_is_round_for_the_footprint():
    # Cell (1, 1)'s corner (0.5, 0.5): a robot on the diagonal below-left of it.
    for gap, expect in ((-MM, True), (MM, False)):
        a = (R + gap) / math.sqrt(2.0)
        hits = one(WAREHOUSE, 0.5 - a, 0.5 - a)
        assert bool(hits) is expect, (gap, hits)
        if expect:
            assert hits[0].cell == (1, 1) and hits[0].depth_m == pytest.approx(MM, abs=1e-12)


def test_the_map_edge_is_a_boundary_contact():
    [c] = one(WAREHOUSE, R - MM, 0.25)
    assert c.kind is ContactKind.BOUNDARY and c.cell == (-1, 0)
    assert c.depth_m == pytest.approx(MM, abs=1e-12)
    assert one(WAREHOUSE, R + MM, 0.25) == []
    far = WAREHOUSE.height * 0.5                                # the top edge
    assert [c.kind for c in one(WAREHOUSE, 0.25, far - R + MM)] == [ContactKind.BOUNDARY]
    assert map_clearance(WAREHOUSE, [0.25, R - MM], [0.25, 0.25], R) == pytest.approx([0.1, -MM])


def test_two_robots_at_the_footprint_distance_plus_minus_one_millimetre():
    d = 2 * R
    [c] = robot_contacts([1.0, 1.0 + d - MM], [2.0, 2.0], R)
    assert (c.kind, c.robot, c.other) == (ContactKind.ROBOT, 0, 1)
    assert c.depth_m == pytest.approx(MM, abs=1e-12)
    assert c.normal == pytest.approx((-1.0, 0.0))              # toward robot 0
    assert robot_contacts([1.0, 1.0 + d + MM], [2.0, 2.0], R) == []
    # Diagonal, and a latched pair is excepted.
    e = (d - MM) / math.sqrt(2.0)
    assert len(robot_contacts([0.0, e], [0.0, e], R)) == 1
    assert robot_contacts([0.0, e], [0.0, e], R, excepted={(0, 1)}) == []


def test_the_log_line_reads_back():
    plant = FleetPlant([Pose2D(0.75, 0.25, 0.0)])
    monitor = CollisionMonitor(plant, WAREHOUSE)
    drive(plant, monitor, 0, (0.0, 0.1, 0.0), 2.0)
    [hit] = monitor.collisions
    line = '[WARN] [1.0] [mock_bridge]: ' + hit.describe(['robot2'])
    parsed = parse_collision_line(line)
    assert parsed['kind'] is ContactKind.OBSTACLE and parsed['robot'] == 'robot2'
    assert parsed['cell'] == (1, 1) and parsed['y'] == pytest.approx(0.5)
    assert parse_collision_line('[launch] ready: 2 simulated robot(s)') is None


# The monitor on a plant -------------------------------------------------------------------------
def drive(plant, monitor, index, twist, seconds, dt=0.02, latches=()):
    """Command ``twist`` (body frame) through the monitor's gate for ``seconds``."""
    wheels = inverse_kinematics(*twist, DEFAULT_ROBOT)
    for _ in range(int(round(seconds / dt))):
        plant.command(index, monitor.gate(index, wheels))
        before = monitor.snapshot()
        plant.step(dt)
        bumps = []
        for latch in latches:
            if latch.update() is LatchEvent.BUMPED:
                bumps.append((latch.a, latch.b, latch.contacts[-1]))
        monitor.after_step(before, bumps)


def test_a_robot_driven_into_a_rack_stops_where_it_touches_and_backs_off_when_told():
    plant = FleetPlant([Pose2D(0.75, 0.25, 0.0)])
    monitor = CollisionMonitor(plant, WAREHOUSE)
    drive(plant, monitor, 0, (0.0, 0.2, 0.0), 3.0)                # +y into rack cell (1, 1)
    [hit] = monitor.collisions                                    # one, though it kept pushing
    assert hit.kind is ContactKind.OBSTACLE and hit.cell == (1, 1)
    assert hit.closing_speed_mps == pytest.approx(0.2, abs=0.02)
    y_stop = plant.true_pose(0).y
    assert y_stop == pytest.approx(0.5 - R, abs=1e-6)             # stopped at first touch
    assert np.all(plant.wheel_speed[0] == 0.0)                    # its wheels held at zero
    assert not monitor.allows(0, inverse_kinematics(0.0, 0.1, 0.0))
    assert monitor.allows(0, inverse_kinematics(0.1, 0.0, 0.0))   # along the rack's face
    drive(plant, monitor, 0, (0.0, -0.1, 0.0), 1.0)               # back off
    assert plant.true_pose(0).y < y_stop - 0.05
    drive(plant, monitor, 0, (0.0, 0.2, 0.0), 2.0)                # and in again: a new collision
    assert len(monitor.collisions) == 2
    assert plant.true_pose(0).y == pytest.approx(0.5 - R, abs=1e-6)


def test_a_robot_crossing_the_map_edge_stops_there():
    plant = FleetPlant([Pose2D(0.25, 0.25, math.pi)])
    monitor = CollisionMonitor(plant, WAREHOUSE)
    drive(plant, monitor, 0, (0.15, 0.0, 0.3), 2.0)               # forward = -x, turning
    [hit] = monitor.collisions
    assert hit.kind is ContactKind.BOUNDARY
    assert plant.true_pose(0).x == pytest.approx(R, abs=1e-6)


def test_two_robots_driving_into_each_other_stop_at_the_footprint_distance():
    plant = FleetPlant([Pose2D(0.25, 2.25, 0.0), Pose2D(1.25, 2.25, math.pi)])
    monitor = CollisionMonitor(plant)                             # no map: robots only
    wheels = inverse_kinematics(0.15, 0.0, 0.0, DEFAULT_ROBOT)
    for _ in range(250):
        for i in (0, 1):
            plant.command(i, monitor.gate(i, wheels))
        before = monitor.snapshot()
        plant.step(0.02)
        monitor.after_step(before)
    [hit] = monitor.collisions
    assert hit.kind is ContactKind.ROBOT and {hit.robot, hit.other} == {0, 1}
    assert hit.closing_speed_mps == pytest.approx(0.3, abs=0.03)
    assert plant.true_pose(0).distance_to(plant.true_pose(1)) == pytest.approx(2 * R, abs=1e-6)
    assert hit.point == pytest.approx((0.75, 2.25), abs=1e-3)


def docking_plant(misalignment_m: float, speed_mps: float):
    """robot_a at (2, 2) heading 0; robot_b 5 cm before its lateral docked pose, ``misalignment_m``
    off along robot_a's x; robot_b closes in along -y at ``speed_mps`` with its latch armed."""
    geometry = DockGeometry(DockMode.LATERAL)
    a = Pose2D(2.0, 2.0, 0.0)
    b = a.compose(geometry.offset_at(0.05))
    plant = FleetPlant([a, Pose2D(b.x + misalignment_m, b.y, 0.0)])
    latch = SimulatedLatch(plant, 0, 1, geometry)
    latch.arm()
    return plant, latch, CollisionMonitor(plant), (0.0, -speed_mps, 0.0)


def test_a_docking_contact_inside_the_capture_envelope_latches_and_is_no_collision():
    plant, latch, monitor, twist = docking_plant(0.002, 0.03)
    drive(plant, monitor, 1, twist, 2.5, latches=[latch])
    assert latch.engaged and monitor.collisions == []


@pytest.mark.parametrize('misalignment_m, speed_mps, reason', [
    (0.010, 0.03, 'longitudinal error'), (0.0, 0.12, 'closing speed')])
def test_a_docking_contact_outside_the_envelope_is_a_docking_collision(misalignment_m, speed_mps,
                                                                       reason):
    plant, latch, monitor, twist = docking_plant(misalignment_m, speed_mps)
    drive(plant, monitor, 1, twist, 2.5, latches=[latch])
    assert not latch.engaged
    [hit] = monitor.collisions                                    # pushed back, not counted again
    assert (hit.kind, hit.robot, hit.other) == (ContactKind.DOCKING, 1, 0)
    assert reason in hit.detail
    assert hit.closing_speed_mps == pytest.approx(speed_mps, abs=0.01)


def test_a_latched_pair_is_excepted_until_its_members_have_separated():
    plant = FleetPlant([Pose2D(2.0, 2.0, 0.0), Pose2D(2.0, 2.0 + 2 * R - 0.002, 0.0)])
    plant.couple(0, 1)
    monitor = CollisionMonitor(plant)
    drive(plant, monitor, 0, (0.1, 0.0, 0.0), 0.5)                # the pair moves, pressed 2 mm
    plant.uncouple(0)
    drive(plant, monitor, 1, (0.0, -0.05, 0.0), 0.04)             # released, pressed 2 mm more
    drive(plant, monitor, 1, (0.0, 0.1, 0.0), 0.6)                # robot_b leaves: 5 cm
    assert monitor.collisions == []
    drive(plant, monitor, 1, (0.0, -0.1, 0.0), 1.5)               # and comes back: a collision
    assert [c.kind for c in monitor.collisions] == [ContactKind.ROBOT]


def test_a_latched_pair_that_hits_a_rack_stops_as_one_body():
    # A pair along the aisle of row 2 (robot_b 0.30 m ahead of robot_a), pushed +y into the rack
    # cells of row 3 (y in [1.5, 2.0]).
    plant = FleetPlant([Pose2D(0.75, 1.2, 0.0), Pose2D(1.05, 1.2, 0.0)])
    plant.couple(0, 1)
    monitor = CollisionMonitor(plant, WAREHOUSE)
    for _ in range(100):
        w = inverse_kinematics(0.0, 0.1, 0.0, DEFAULT_ROBOT)
        plant.command(0, w)
        plant.command(1, w)
        before = monitor.snapshot()
        plant.step(0.02)
        monitor.after_step(before)
    assert [c.kind for c in monitor.collisions] == [ContactKind.OBSTACLE]
    assert plant.true_pose(0).y == pytest.approx(1.5 - R, abs=1e-5)
    assert plant.true_pose(1).x - plant.true_pose(0).x == pytest.approx(0.3, abs=1e-9)


# Brute force ------------------------------------------------------------------------------------
STEP = 0.001                                 # sampling resolution [m]
SURE = 0.003                                 # depth beyond which sampling cannot miss [m]
_OFFS = np.arange(-R, R + STEP / 2, STEP)
_GX, _GY = np.meshgrid(_OFFS, _OFFS)
_DISC = np.hypot(_GX, _GY) < R
_PX, _PY = _GX[_DISC], _GY[_DISC]                # points of the open disc on a 1 mm grid


def sampled_map_hit(grid: Grid, x: float, y: float) -> bool:
    s = grid.cell_size_m
    col = np.floor((x + _PX) / s).astype(int)
    row = np.floor((y + _PY) / s).astype(int)
    inside = (col >= 0) & (col < grid.width) & (row >= 0) & (row < grid.height)
    if not inside.all():
        return True
    return bool(grid.blocked[row, col].any())


near_edge = st.builds(lambda k, e: k * 0.5 + e, st.integers(0, 5),
                      st.sampled_from([-1, 1]).flatmap(lambda sg: st.floats(R - 0.006, R + 0.006)
                                                       .map(lambda v: sg * v)))
coordinate = st.one_of(st.floats(0.0, 3.0), near_edge)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blocked=st.lists(st.booleans(), min_size=36, max_size=36), x=coordinate, y=coordinate)
def test_map_contacts_agree_with_sampled_points(blocked, x, y):
    grid = Grid(np.array(blocked).reshape(6, 6), cell_size_m=0.5)
    hits = map_contacts(grid, [x], [y], R)
    depth = max((c.depth_m for c in hits), default=-math.inf)
    sampled = sampled_map_hit(grid, x, y)
    if sampled:                     # a point of the disc in a blocked cell: an overlap
        assert depth > 0, (x, y, hits)
    if depth > SURE:                # deeper than the sampling can miss
        assert sampled, (x, y, hits)
    if not hits:
        assert not sampled


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-0.5, 0.5), y=st.floats(-0.5, 0.5))
def test_robot_contacts_agree_with_sampled_points(x, y):
    depth = 2 * R - math.hypot(x, y)
    sampled = bool((np.hypot(_PX - x, _PY - y) < R).any())
    contacts = robot_contacts([0.0, x], [0.0, y], R)
    assert bool(contacts) == (depth > 0)
    if sampled:
        assert contacts
    if depth > SURE:
        assert sampled
