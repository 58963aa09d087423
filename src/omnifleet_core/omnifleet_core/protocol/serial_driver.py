"""The serial ``RobotDriver`` (omnifleet_core/driver.py): the STM32 motor controller over its UART.

A ``HostLink`` (host_link.py: handshake, COMMAND frames, odometry from the cumulative counts, the
link's safety rules) run by a ``LinkDriver`` (serial_link.py: the port, its reader thread). Every valid
STATE frame (100 Hz) becomes a ``DriverUpdate``, delivered on the link thread and stamped with the time
the MCU took the readings (its clock mapped to the host's). The latch switch is the STATE frame's latch
bit ENGAGED (never the actuator's state), or None when no switch is wired (``latch_sensor=False``).
Wheel targets hold for ``command_timeout_s`` (HostLinkConfig.targets_hold_s), then become zero.
"""
from __future__ import annotations

from typing import Sequence

from omnifleet_core.driver import DriverUpdate, UpdateCallback
from omnifleet_core.geometry import Pose2D
from omnifleet_core.protocol.frames import LatchCommand, LatchState
from omnifleet_core.protocol.host_link import HostLink, HostLinkConfig, LinkState, OdometryUpdate
from omnifleet_core.protocol.serial_link import LinkDriver, SerialTransport

# Of the reported mean yaw rate [rad^2/s^2]: the nominal MEMS gyro of the robot's board.
GYRO_VARIANCE = 1e-4


class SerialDriver:
    """One robot's STM32 on ``port`` (module docstring)."""

    kind = 'serial'

    def __init__(self, port: str, config: HostLinkConfig = HostLinkConfig(),
                 initial_pose: Pose2D = Pose2D(), baud: int = 115200, latch_sensor: bool = True,
                 on_state=None, transport: SerialTransport | None = None):
        """``on_state(before, after)``: called on the link thread when the LinkState changes."""
        self.port = port
        self.latch_sensor = latch_sensor
        self.link = HostLink(config, initial_pose)
        self._on_update: UpdateCallback | None = None
        self.driver = LinkDriver(transport or SerialTransport(port, baud), self.link,
                                 on_update=self._update, on_state=on_state)

    # RobotDriver ---------------------------------------------------------------------------------
    def start(self, on_update: UpdateCallback) -> None:
        self._on_update = on_update
        self.driver.start()

    def stop(self) -> None:
        try:
            self.driver.set_wheel_speeds((0.0, 0.0, 0.0))
        finally:
            self.driver.stop()

    def set_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float]) -> None:
        self.driver.set_wheel_speeds(wheel_speeds_rad_s)

    def set_latch(self, engage: bool) -> bool:
        with self.driver.lock:
            if not self.link.configured:
                return False
        self.driver.set_latch(LatchCommand.ENGAGE if engage else LatchCommand.RELEASE)
        return True

    def reseed_odometry(self, pose: Pose2D) -> Pose2D:
        with self.driver.lock:                 # the link thread integrates under it
            return self.link.odometry.reseed(pose)

    @property
    def link_state(self) -> LinkState:
        return self.link.state

    def gyro_variance(self, period_s: float) -> float:
        return GYRO_VARIANCE

    def describe(self) -> str:
        return f'STM32 on {self.port}'

    def diagnostic_values(self) -> dict:
        with self.driver.lock:
            link, s = self.link, self.link.stats
            return {
                'state': link.state.value, 'port': self.port,
                'frames_ok': s.frames_ok, 'frames_bad': s.frames_bad,
                'bad_by_reason': ','.join(f'{k}={v}' for k, v in sorted(s.bad_by_reason.items())),
                'state_frames': s.state_frames, 'state_frames_missed': s.state_frames_missed,
                'commands_sent': s.commands_sent, 'hellos_sent': s.hellos_sent,
                'hellos_acked': s.hellos_acked, 'hellos_rejected': s.hellos_rejected,
                'mcu_reboots': s.mcu_reboots, 'stale_events': s.stale_events,
                'port_opens': s.port_opens, 'port_losses': s.port_losses,
                'mcu_bad_frames': s.mcu_bad_frames, 'mcu_watchdog_faults': s.mcu_watchdog_faults,
                'implausible_states': s.implausible_states,
                'bytes_in': s.bytes_in, 'bytes_out': s.bytes_out,
                'firmware_version': '' if link.firmware_version is None else
                f'{link.firmware_version >> 8}.{link.firmware_version & 0xFF}',
                'device_id': '' if link.device_id is None else f'0x{link.device_id:08x}',
                'last_error': self.driver.transport.last_error,
            }

    # The link thread -----------------------------------------------------------------------------
    def _update(self, u: OdometryUpdate) -> None:
        if self._on_update is None:
            return
        self._on_update(DriverUpdate(
            pose=u.pose, twist=u.twist, wheel_angles_rad=u.wheel_angles_rad,
            wheel_speeds_rad_s=u.wheel_speeds_rad_s, distance_m=self.link.odometry.distance_m,
            host_time_s=u.host_time_s, gyro_z_rad_s=u.gyro_z_rad_s, gyro_period_s=u.dt_s,
            latch_engaged=bool(u.state.latch & LatchState.ENGAGED) if self.latch_sensor else None))
