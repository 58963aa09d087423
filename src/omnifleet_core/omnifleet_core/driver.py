"""One robot's drive electronics as the host sees them, simulated or real: ``RobotDriver``.

The bridge node (omnifleet_ros/bridge.py) reaches a robot only through this interface, so the ROS
side (cmd_vel, odom, wheel_states, imu, latch, latch_engaged, TF, diagnostics) is one implementation
for simulation and hardware. Two drivers implement it:

* ``omnifleet_core.sim.driver.SimDriver``: robot ``index`` of a ``SimWorld`` (sim/world.py), driven
  in-process (its wheel speeds are the plant's commands, its encoders the plant's counts);
* ``omnifleet_core.protocol.serial_driver.SerialDriver``: the STM32 motor controller over the serial
  link (protocol/host_link.py, docs/protocol.md), on hardware or on a pty with the simulated MCU.

Units and frames:

* :meth:`RobotDriver.set_wheel_speeds`: the three wheel speeds [rad/s], wheel order and sign of
  omnifleet_core.kinematics (``inverse_kinematics`` of a body twist), saturated by the driver at the
  robot's wheel-speed limit by one common factor. A command holds for ``command_timeout_s``: without a
  newer one in that time the driver commands zero (a bridge whose commander died stops its robot).
* :meth:`RobotDriver.set_latch`: the docking latch actuator, True = engage (arm), False = release;
  returns False when the robot cannot be commanded now (a serial link not configured).
* Odometry updates (:class:`DriverUpdate`), delivered to the ``on_update`` callback given at
  :meth:`RobotDriver.start`: one per odometry sample (a STATE frame at 100 Hz over serial; each world
  step in simulation), from the driver's thread (serial) or from whoever steps the world (simulation).
* :meth:`RobotDriver.reseed_odometry`: the odometry goes on from a given pose (odom frame), its
  counts baseline kept (omnifleet_core.odometry: ``WheelOdometry.reseed``); the next update reports it.
* :attr:`RobotDriver.link_state`: ``LinkState`` of protocol/host_link.py (a simulated robot's link is
  always OK).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, Sequence, runtime_checkable

from omnifleet_core.geometry import Pose2D
from omnifleet_core.protocol.host_link import LinkState

__all__ = ['DriverUpdate', 'LinkState', 'RobotDriver', 'UpdateCallback']


@dataclass(slots=True)
class DriverUpdate:
    """One odometry sample of a robot's drive electronics."""

    pose: Pose2D                                   # wheel odometry, odom frame [m, rad]
    twist: tuple[float, float, float]              # body frame: vx, vy [m/s], wz [rad/s]
    wheel_angles_rad: Sequence[float]              # cumulative encoder angles of wheels 1..3 [rad]
    wheel_speeds_rad_s: Sequence[float]            # measured over the sample's interval [rad/s]
    distance_m: float                              # travelled by the odometry so far [m]
    # When the readings were taken, on the host's time.monotonic() clock [s].
    host_time_s: float
    # The gyro: mean yaw rate [rad/s] over gyro_period_s of readings (0: no gyro reading in it).
    gyro_z_rad_s: float = 0.0
    gyro_period_s: float = 0.0
    # The latch switch (closed = the latch holds the robot it faces); None: no switch is read.
    latch_engaged: bool | None = None


UpdateCallback = Callable[[DriverUpdate], None]


@runtime_checkable
class RobotDriver(Protocol):
    """What a bridge needs of a robot (module docstring: units, frames, timing)."""

    #: a short name of the driver kind, for logs and diagnostics ('sim', 'serial')
    kind: str

    def start(self, on_update: UpdateCallback) -> None:
        """Begin delivering odometry updates to ``on_update``."""

    def stop(self) -> None:
        """Stop the wheels and end the driver's I/O."""

    def set_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float]) -> None:
        """New wheel speed targets [rad/s], held for at most the command timeout."""

    def set_latch(self, engage: bool) -> bool:
        """Engage (arm) or release the docking latch; False if it cannot be commanded now."""

    def reseed_odometry(self, pose: Pose2D) -> Pose2D:
        """The odometry goes on from ``pose`` (odom frame); returns the pose it replaced."""

    @property
    def link_state(self) -> LinkState:
        """The state of the link to the robot's electronics."""

    def gyro_variance(self, period_s: float) -> float:
        """Variance [rad^2/s^2] of a gyro mean rate over ``period_s`` of readings."""

    def describe(self) -> str:
        """One line for the bridge's diagnostics message: what the driver is connected to."""

    def diagnostic_values(self) -> dict:
        """Key/value pairs for the bridge's diagnostics (counters, link statistics)."""
