"""The simulated ``RobotDriver`` (omnifleet_core/driver.py): one robot of a ``SimWorld``, in-process.

``SimDriver`` commands robot ``index`` of the world by wheel speeds (``SimWorld.command``: not into a
contact), arms and releases its latch (``SimWorld.set_latch``), and turns the plant's encoder counts
into odometry (``WheelOdometry``, as a bridge does with the MCU's counts), the gyro means of
sim/sensors.py into the update's gyro rate, and the world's latch of this robot into the latch switch.
It has no thread: whoever steps the world calls :meth:`SimDriver.sample` after each step (holding the
world's lock), which delivers the update. A wheel command holds for ``command_timeout_s`` of real time
(:meth:`SimDriver.expire`, which ``RealTimeStepper`` calls before each chunk of plant time).

``RealTimeStepper`` runs a world in real time for its in-process drivers, as a robot's world runs
while its computer is busy: each :meth:`RealTimeStepper.advance` steps the plant by the time since the
previous one, in chunks of at most MAX_STEP_S, each with the wheels stopped for the drivers whose
command is older than their timeout at its end; a stall beyond MAX_STALL_S (a paused process) pauses the
world. When a ``BoardLoop`` (sim/mcu.py) steps the world (robots behind simulated MCUs in it), the
stepper only expires the in-process drivers' commands.
"""
from __future__ import annotations

import math
import time
from typing import Sequence

from omnifleet_core.driver import DriverUpdate, LinkState, UpdateCallback
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import saturate_wheel_speeds
from omnifleet_core.odometry import WheelOdometry
from omnifleet_core.sim.world import SimWorld

MAX_STEP_S = 0.1        # the plant steps at most this much at once: the command timeout's grain [s]
MAX_STALL_S = 5.0       # a longer stall of the stepping process pauses the simulated world [s]
_ZERO = (0.0, 0.0, 0.0)


class SimDriver:
    """Robot ``index`` of ``world`` (module docstring). ``initial_pose``: where its odometry starts
    (odom frame)."""

    kind = 'sim'

    def __init__(self, world: SimWorld, index: int, initial_pose: Pose2D = Pose2D(),
                 command_timeout_s: float = 0.5):
        if not command_timeout_s > 0:
            raise ValueError(f'command_timeout_s: must be > 0, got {command_timeout_s}')
        self.world = world
        self.index = index
        self.command_timeout_s = command_timeout_s
        self.odometry = WheelOdometry(world.params, initial_pose)
        self.last_command_s = -math.inf         # time.monotonic() of the last wheel command
        self._rad_per_count = 2.0 * math.pi / world.params.counts_per_rev
        self._gyro_density = world.plant.profile.gyro_noise_density_rad_s_sqrt_hz
        self._last_counts: list[float] | None = None
        self._on_update: UpdateCallback | None = None

    # RobotDriver ---------------------------------------------------------------------------------
    def start(self, on_update: UpdateCallback) -> None:
        self._on_update = on_update

    def stop(self) -> None:
        with self.world.lock:
            self.world.stop(self.index)

    def set_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float]) -> None:
        wheels = saturate_wheel_speeds(wheel_speeds_rad_s, params=self.world.params)
        with self.world.lock:
            self.world.command(self.index, wheels)
        self.last_command_s = time.monotonic()

    def set_latch(self, engage: bool) -> bool:
        with self.world.lock:
            self.world.set_latch(self.index, bool(engage))
        return True

    def reseed_odometry(self, pose: Pose2D) -> Pose2D:
        with self.world.lock:
            return self.odometry.reseed(pose)

    @property
    def link_state(self) -> LinkState:
        return LinkState.OK

    def gyro_variance(self, period_s: float) -> float:
        """White noise of a mean over ``period_s`` (the profile's density); the bias (turn-on,
        random walk) comes on top."""
        return self._gyro_density ** 2 / period_s

    def describe(self) -> str:
        return f'simulated (robot {self.index} of the world)'

    def diagnostic_values(self) -> dict:
        with self.world.lock:
            slot = self.world.latches[self.index]
            return {'latch_armed': slot.armed, 'latch_engaged': slot.engaged, 'latch_bumps': slot.bumps,
                    'cmd_vel_age_s': f'{time.monotonic() - self.last_command_s:.2f}'}

    # The world's side ----------------------------------------------------------------------------
    def expire(self, t_s: float) -> None:
        """Stop the wheels if the last command is older than the timeout at ``t_s`` (monotonic)."""
        if t_s - self.last_command_s > self.command_timeout_s:
            self.world.stop(self.index)

    def sample(self, dt_s: float) -> DriverUpdate:
        """After the world stepped (``dt_s`` since the previous sample; its lock held): the update of
        this instant, delivered to the callback and returned."""
        world, i, k = self.world, self.index, self._rad_per_count
        counts = world.plant.encoder_counts(i).tolist()     # 3 Python numbers: cheaper than numpy here
        pose = self.odometry.update(counts, dt_s)
        last, self._last_counts = self._last_counts, counts
        if last is not None and dt_s > 0:
            f = k / dt_s
            speeds = [(c - p) * f for c, p in zip(counts, last)]
        else:
            speeds = _ZERO
        gyro = world.sensors.take_gyro_mean(i)
        update = DriverUpdate(pose, self.odometry.twist, [c * k for c in counts], speeds,
                              self.odometry.distance_m, world.clock_offset_s + world.time_s,
                              *(gyro or (0.0, 0.0)), latch_engaged=world.latch_engaged(i))
        if self._on_update is not None:
            self._on_update(update)
        return update


class RealTimeStepper:
    """Steps ``world`` in real time for the in-process ``drivers`` (module docstring)."""

    def __init__(self, world: SimWorld, drivers: Sequence[SimDriver], stepped_elsewhere: bool = False):
        self.world = world
        self.drivers = list(drivers)
        self.stepped_elsewhere = stepped_elsewhere     # a BoardLoop steps the world
        self._last = time.monotonic()
        # The world's clock: plant time plus this offset is the time.monotonic() it is simulated at.
        world.clock_offset_s = self._last - world.time_s

    def advance(self, now: float) -> float:
        """Bring the world to ``now`` (time.monotonic(); the world's lock held). Returns the time
        since the previous call [s], at most MAX_STALL_S."""
        world = self.world
        elapsed = min(now - self._last, MAX_STALL_S)
        if self.stepped_elsewhere:
            for d in self.drivers:
                d.expire(now)
        else:
            world.clock_offset_s += (now - self._last) - elapsed      # a stall's lost time
            chunks = max(1, math.ceil(elapsed / MAX_STEP_S - 1e-9))
            h = elapsed / chunks
            for k in range(chunks):
                chunk_end = now - elapsed + (k + 1) * h
                for d in self.drivers:
                    d.expire(chunk_end)
                world.step(h)
        self._last = now
        return elapsed
