"""The simulated world (omnifleet_core/sim/world.py): one world whichever way each robot is driven.

In-process: the latch captures inside its envelope and bumps outside it, the dock sensor reads while
armed. Through simulated MCUs running the firmware C (two boards of one world in one BoardLoop, over
real ptys): their robots meet in that world (a robot-robot collision), and a board's latch actuator
arms that robot's latch in the world."""
from __future__ import annotations

import math
import time

import serial

from omnifleet_core.docking import DockGeometry, DockMode, LatchEvent
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.protocol import (CommandFrame, FrameType, HelloFrame, LatchCommand, LatchState,
                                     StateFrame, StreamDecoder, encode_frame)
from omnifleet_core.sim.contacts import ContactKind
from omnifleet_core.sim.mcu import BoardLoop, SimulatedMcu
from omnifleet_core.sim.world import SimWorld

G = DockGeometry(DockMode.LATERAL)


def _world_with_b_at(offset_x: float, offset_theta: float = 0.0) -> SimWorld:
    """robot 0 at the origin; robot 1 3 cm out from its lateral docked pose, ``offset_x`` across."""
    d, (ux, uy) = G.docked_offset, G.outward
    b = Pose2D(d.x + 0.03 * ux + offset_x, d.y + 0.03 * uy, d.theta + offset_theta)
    return SimWorld([Pose2D(), b], 'ideal')


def _close_in(world: SimWorld, seconds: float = 2.0) -> list:
    """robot 1 armed, driven toward robot 0 at 0.03 m/s (its body frame: -y toward robot 0)."""
    world.set_latch(1, True)
    world.command(1, inverse_kinematics(0.0, -0.03, 0.0))
    news = []
    for _ in range(int(seconds / 0.005)):
        world.step(0.005)
        news += world.take_latch_news()
        if world.latch_engaged(1):
            world.stop(1)
    return news


def test_the_latch_captures_inside_its_envelope_and_the_sensor_reads_while_armed():
    world = _world_with_b_at(0.002)
    news = _close_in(world)
    assert [n.event for n in news] == [LatchEvent.ENGAGED] and world.latch_engaged(1)
    assert world.plant.coupling_of(1) is not None and world.take_collisions() == []
    readings = world.take_readings()
    assert readings and all(r.robot == 1 and r.beacon == 0 for r in readings)
    assert abs(readings[0].reading.pose.x - G.docked_offset.x - 0.002) < 0.005
    world.set_latch(1, False)                        # released: the pair comes apart
    assert not world.latch_engaged(1) and world.plant.coupling_of(1) is None


def test_outside_the_envelope_the_robots_bump_and_it_is_a_docking_collision():
    world = _world_with_b_at(0.008)                  # 8 mm across: the envelope allows 5
    news = _close_in(world, 1.5)
    assert news and news[0].event is LatchEvent.BUMPED and not world.latch_engaged(1)
    assert 'longitudinal error +8.0 mm' in news[0].record.reason, news[0].record.reason
    kinds = [c.kind for c in world.take_collisions()]
    assert ContactKind.DOCKING in kinds, kinds
    assert world.latches[1].bumps >= 1


def _hello_and(port, frames):
    port.write(encode_frame(HelloFrame(1, 1e-4, 1e-3, 0.0, 1 / 7260, 6000.0, command_timeout_ms=200)))
    time.sleep(0.05)
    for f in frames:
        port.write(encode_frame(f))


def _states(port, dec, seconds: float) -> list[StateFrame]:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        out += [f for f in dec.feed(port.read(max(1, port.in_waiting))) if isinstance(f, StateFrame)]
    return out


def test_two_boards_of_one_world_meet_and_a_board_arms_its_robots_latch(tmp_path):
    # robot 0 stands; robot 1, 0.40 m ahead of it (+x) facing -x, is driven by its firmware forward
    # into robot 0 (footprints 0.15 m: contact after 0.10 m).
    world = SimWorld([Pose2D(0.0, 0.0, 0.0), Pose2D(0.40, 0.0, math.pi)], 'ideal_motor')
    boards = [SimulatedMcu(world=world, index=i, seed=i, link_path=str(tmp_path / f'r{i}.tty'))
              for i in range(2)]
    loop = BoardLoop(world, boards).start()
    try:
        counts_per_rad = 3960 / (2 * math.pi)
        ahead = tuple(int(w * counts_per_rad) for w in inverse_kinematics(0.15, 0.0, 0.0))
        with serial.Serial(boards[1].port, 115200, timeout=0.01) as port1, \
                serial.Serial(boards[0].port, 115200, timeout=0.01) as port0:
            _hello_and(port0, [CommandFrame(2, (0, 0, 0), latch=LatchCommand.ENGAGE)])
            _hello_and(port1, [])
            dec0 = StreamDecoder(accept=[FrameType.STATE])
            end, seq, hits = time.monotonic() + 20.0, 2, []
            while time.monotonic() < end and not hits:
                port1.write(encode_frame(CommandFrame(seq, ahead)))
                seq += 1
                states0 = _states(port0, dec0, 0.05)
                with world.lock:
                    hits = [c for c in world.contacts.collisions if c.kind is ContactKind.ROBOT]
            assert hits, 'the two boards\' robots never met'
            with world.lock:
                gap = world.true_pose(0).distance_to(world.true_pose(1)) - 0.30
                armed = world.latches[0].armed
            assert abs(gap) < 0.002, gap            # stopped where the footprints touched
            assert armed and boards[0].latch_actuator_on and not world.latches[1].armed
            states0 = states0 or _states(port0, dec0, 0.1)
            assert states0 and states0[-1].latch & LatchState.ACTUATOR_ON
            assert not states0[-1].latch & LatchState.ENGAGED      # armed, holding nothing
    finally:
        loop.stop()
