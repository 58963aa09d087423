"""The simulated world: every robot's plant, their contacts, the docking latches and the dock sensors.

One ``SimWorld`` holds the robots of a simulation, however each is driven: in-process by wheel speed
commands (:meth:`command`: the simulated driver of sim/driver.py) or by PWM duties from a simulated
motor controller running the firmware's C (:meth:`drive`, sim/mcu.py behind a pty). What a robot does
to the world is the same either way:

* the plant (sim/plant.py: ``FleetPlant``) moves every robot; a latched pair moves rigidly;
* contacts (sim/contacts.py: ``CollisionMonitor``) against the map and between robots stop the robots
  involved and gate motion further into them; a command into a contact is not obeyed;
* each robot's latch (docking/latch.py): armed (:meth:`set_latch`: the latch actuator), it faces the
  nearest robot (LATERAL when on that robot's +y side, LONGITUDINAL when behind it); at contact it
  engages inside the capture envelope (the plant couples the pair), otherwise the robots bump (robot_b
  sprung back, a collision of kind DOCKING). :meth:`latch_engaged` is the latch switch;
* the dock sensor (docking/sensor.py: an IR/ToF beacon pair): while a robot's latch is armed and not
  engaged, it reads its pose in the nearest robot's frame at 20 Hz (:meth:`take_readings`);
* the gyro and the floor-code camera (sim/sensors.py: ``FleetSensors``, gyro means per robot).

Ground truth (:meth:`true_pose`) is for evaluation and publication as such, never for control.
:meth:`step` advances everything by a duration; :meth:`step_to` to a plant time. The events of the
steps (collisions, latch engagements and bumps, dock sensor readings) queue until taken. ``lock``
serialises the world between the threads that drive it (a simulated MCU's loop, a node's callbacks).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from omnifleet_core.docking.geometry import DockGeometry, DockMode
from omnifleet_core.docking.latch import ContactRecord, LatchEvent, SimulatedLatch
from omnifleet_core.docking.sensor import RelativePoseReading, RelativePoseSensor
from omnifleet_core.fair_lock import FairLock
from omnifleet_core.geometry import Pose2D
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_core.sim.contacts import CollisionMonitor
from omnifleet_core.sim.noise import NoiseProfile
from omnifleet_core.sim.plant import FleetPlant
from omnifleet_core.sim.sensors import FleetSensors


@dataclass(frozen=True)
class LatchNews:
    """A latch event of a step: robot ``robot``'s latch engaged or bumped robot ``peer``."""

    robot: int
    peer: int
    event: LatchEvent
    record: ContactRecord


@dataclass(frozen=True)
class DockReading:
    """A dock sensor reading of robot ``robot``: its pose in robot ``beacon``'s frame."""

    robot: int
    beacon: int
    reading: RelativePoseReading


class _Latch:
    """One robot's latch: the actuator (armed), the latch toward the robot it faces, its sensor."""

    def __init__(self):
        self.armed = False
        self.latch: SimulatedLatch | None = None
        self.sensor: RelativePoseSensor | None = None
        self.peer = -1
        self.mode = 0
        self.bumps_before = 0
        self.last_bump_reason = ''

    @property
    def engaged(self) -> bool:
        return self.latch is not None and self.latch.engaged

    @property
    def bumps(self) -> int:
        return self.bumps_before + (self.latch.bumps if self.latch is not None else 0)


class SimWorld:
    def __init__(self, initial_poses: Sequence[Pose2D] | None = None,
                 profile: NoiseProfile | str = 'ideal', seed: int = 0, grid=None,
                 params: RobotParams = DEFAULT_ROBOT, plant: FleetPlant | None = None):
        """The robots at ``initial_poses`` (map frame), or those of an existing ``plant``; ``grid``
        the map whose blocked cells and edge they collide with (None: robots against each other)."""
        self.plant = plant if plant is not None else FleetPlant(initial_poses, profile, seed=seed,
                                                                 params=params)
        self.params = self.plant.params
        self.seed = seed
        self.lock = FairLock()             # reentrant, first come first served (fair_lock.py)
        # time.monotonic() at plant time 0, for whoever runs the world in real time (BoardLoop).
        self.clock_offset_s = time.monotonic() - self.plant.time_s
        self.contacts = CollisionMonitor(self.plant, grid, params=self.params)
        self.sensors = FleetSensors(self.plant, seed=seed, encoder_rate_hz=0.0, gyro_means=True)
        self.latches = [_Latch() for _ in range(self.plant.n)]
        self._collisions: list = []
        self._latch_news: list[LatchNews] = []
        self._readings: list[DockReading] = []

    @property
    def n(self) -> int:
        return self.plant.n

    @property
    def time_s(self) -> float:
        return self.plant.time_s

    def true_pose(self, index: int) -> Pose2D:
        return self.plant.true_pose(index)

    # Inputs --------------------------------------------------------------------------------------
    def command(self, index: int, wheel_speeds_rad_s: Sequence[float]) -> None:
        """Robot ``index``'s wheel speeds [rad/s] (an in-process driver), not into a contact."""
        self.plant.command(index, self.contacts.gate(index, wheel_speeds_rad_s))

    def drive(self, index: int, duties: Sequence[float]) -> None:
        """Robot ``index``'s PWM duties in [-1, 1] (a motor controller's output), not into a contact
        (the duty taken as the speed it asks of the motor)."""
        w0 = self.params.no_load_speed_rad_s
        gated = self.contacts.gate(index, [d * w0 for d in duties])
        self.plant.drive(index, np.clip(gated / w0, -1.0, 1.0))

    def stop(self, index: int) -> None:
        self.plant.stop(index)

    def set_latch(self, index: int, armed: bool) -> None:
        """The latch actuator of robot ``index``: armed (engage) or released (the pair comes apart)."""
        slot = self.latches[index]
        if armed == slot.armed:
            return
        slot.armed = armed
        if armed:
            slot.sensor = RelativePoseSensor(self.seed * 1000 + index, start_time_s=self.plant.time_s)
            return
        if slot.latch is not None:
            slot.bumps_before += slot.latch.bumps
            slot.latch.release()
        slot.latch = slot.sensor = None
        slot.peer = -1

    def latch_engaged(self, index: int) -> bool:
        """The latch switch of robot ``index``: closed when its latch holds the robot it faces."""
        return self.latches[index].engaged

    # Stepping ------------------------------------------------------------------------------------
    def step(self, duration_s: float) -> None:
        """Advance the world by ``duration_s`` [s]: the plant, then the latches at their contacts,
        the dock sensors, and the contacts (their collisions queue for :meth:`take_collisions`)."""
        if duration_s <= 0:
            return
        before = self.contacts.snapshot()
        self.plant.step(duration_s)
        bumps = self._step_latches()
        self._collisions += self.contacts.after_step(before, bumps)

    def step_to(self, t_s: float) -> None:
        """Advance the world to plant time ``t_s`` (nothing when it is there already)."""
        if t_s > self.plant.time_s:
            self.step(t_s - self.plant.time_s)

    def take_collisions(self) -> list:
        out, self._collisions = self._collisions, []
        return out

    def take_latch_news(self) -> list[LatchNews]:
        out, self._latch_news = self._latch_news, []
        return out

    def take_readings(self) -> list[DockReading]:
        out, self._readings = self._readings, []
        return out

    def _candidate(self, index: int) -> tuple[int, int] | None:
        """The robot whose docking side robot ``index`` faces, nearest first, and the dock mode:
        LATERAL when it is on that robot's +y side, LONGITUDINAL when behind it (-x); else None."""
        me = self.plant.true_pose(index)
        best = None
        for j in range(self.n):
            if j == index:
                continue
            holder = self.plant.coupling_of(j)
            if holder is not None and index not in (holder.a, holder.b):
                continue
            rel = me.relative_to(self.plant.true_pose(j))
            d = math.hypot(rel.x, rel.y)
            if best is None or d < best[0]:
                best = (d, j, rel)
        if best is None:
            return None
        _, j, rel = best
        if rel.y > 0 and abs(rel.y) >= abs(rel.x):
            return j, int(DockMode.LATERAL)
        if rel.x < 0 and abs(rel.x) > abs(rel.y):
            return j, int(DockMode.LONGITUDINAL)
        return None

    def _step_latches(self) -> list[tuple[int, int, ContactRecord]]:
        """After a plant step: contact (engage or bump) for armed latches, the dock sensors'
        readings. Returns the bumps as (robot_a, robot_b, record) for the contact monitor."""
        bumps = []
        for i, slot in enumerate(self.latches):
            if not slot.armed:
                continue
            if not slot.engaged:
                candidate = self._candidate(i)
                if candidate is not None and (slot.latch is None or (
                        slot.latch.a, int(slot.latch.geometry.mode)) != candidate):
                    if slot.latch is not None:
                        slot.bumps_before += slot.latch.bumps
                    slot.latch = SimulatedLatch(self.plant, candidate[0], i,
                                                DockGeometry(DockMode(candidate[1]), self.params))
                    slot.latch.arm()
                    slot.peer, slot.mode = candidate
                if slot.latch is not None:
                    event = slot.latch.update()
                    if event is not LatchEvent.NONE:
                        record = slot.latch.contacts[-1]
                        self._latch_news.append(LatchNews(i, slot.latch.a, event, record))
                        if event is LatchEvent.BUMPED:
                            slot.last_bump_reason = record.reason
                            bumps.append((slot.latch.a, i, record))
            if slot.sensor is not None and not slot.engaged:
                self._read_sensor(i, slot.sensor)
        return bumps

    def _read_sensor(self, i: int, sensor: RelativePoseSensor) -> None:
        """Robot ``i``'s dock sensor reads the beacon of the nearest robot in range."""
        me = self.plant.true_pose(i)
        near = min((j for j in range(self.n) if j != i),
                   key=lambda j: me.distance_to(self.plant.true_pose(j)), default=None)
        if near is None:
            return
        for reading in sensor.poll(self.plant.time_s, self.plant.true_pose(near), me):
            self._readings.append(DockReading(i, near, reading))
