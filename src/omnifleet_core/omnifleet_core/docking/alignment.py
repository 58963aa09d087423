"""Soft alignment: the relative-pose estimate and the fine alignment controller of robot_b.

``RelativePoseFilter`` keeps robot_b's pose in robot_a's frame (robot_a stands still while robot_b
docks): robot_b's own odometry increments predict it between readings, each relative-pose sensor
reading pulls it toward the reading by ``gain`` (a constant-gain filter: with 20 Hz readings of 1 mm
noise, gain 0.25 leaves about 0.4 mm of noise and no lag, because the odometry carries the motion).

``FineAligner`` turns the estimate into robot_b's body twist with the omnidirectional base. Errors
are taken in robot_a's frame (inertial while robot_a stands), split into the gap along the approach
axis and the misalignment across it:
  * ``servo``: drive to a pose (staging, back-off): velocity = k_position x error, capped at
    ``max_speed_mps``; yaw rate = k_heading x heading error, capped;
  * ``close``: move toward contact at ``closing_speed_mps`` along the approach axis while the same
    feedback keeps correcting the misalignment and the heading.
The world velocity is turned into robot_b's body frame at its estimated heading. The wheel speeds are
then pre-compensated for the PWM dead zone (a slow approach is otherwise lost in it) and turned back
into the body twist that the bridge's inverse kinematics maps to exactly those wheel speeds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from omnifleet_core.control.base import ControlCommand
from omnifleet_core.docking.coupled import dead_zone_inverse
from omnifleet_core.docking.geometry import DockErrors, DockGeometry
from omnifleet_core.docking.sensor import RelativePoseReading
from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.kinematics import forward_kinematics, inverse_kinematics, saturate_wheel_speeds
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


class RelativePoseFilter:
    """robot_b's pose in robot_a's frame from its odometry increments and sensor readings."""

    def __init__(self, gain: float = 0.25):
        if not 0 < gain <= 1:
            raise ValueError(f'gain must be in (0, 1], got {gain!r}')
        self.gain = gain
        self.pose: Pose2D | None = None
        self.last_reading_s = -math.inf
        self.readings = 0

    def reset(self) -> None:
        self.pose = None
        self.last_reading_s = -math.inf
        self.readings = 0

    def predict(self, body_increment: Pose2D) -> None:
        """robot_b moved by ``body_increment`` (its odometry pose change, in its own frame)."""
        if self.pose is not None:
            self.pose = self.pose.compose(body_increment)

    def correct(self, reading: RelativePoseReading) -> None:
        z = reading.pose
        self.readings += 1
        self.last_reading_s = max(self.last_reading_s, reading.t_s)
        if self.pose is None:
            self.pose = z
            return
        g = self.gain
        p = self.pose
        self.pose = Pose2D(p.x + g * (z.x - p.x), p.y + g * (z.y - p.y),
                           wrap_angle(p.theta + g * wrap_angle(z.theta - p.theta)))


@dataclass(frozen=True)
class AlignerConfig:
    k_position: float = 2.0            # [1/s]
    k_heading: float = 2.0             # [1/s]
    max_speed_mps: float = 0.08
    max_turn_rate_rad_s: float = 0.5
    closing_speed_mps: float = 0.035   # below the latch's 0.05 m/s limit with margin for gain errors
    pwm_dead_zone: float = 0.10        # the drive's nominal dead zone (0 for an ideal drive)

    def __post_init__(self) -> None:
        for name in ('k_position', 'k_heading', 'max_speed_mps', 'max_turn_rate_rad_s',
                     'closing_speed_mps'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'AlignerConfig.{name} must be a finite number > 0, got {value!r}')
        if not 0 <= self.pwm_dead_zone < 1:
            raise ValueError(f'AlignerConfig.pwm_dead_zone must be in [0, 1), got {self.pwm_dead_zone!r}')


class FineAligner:
    """robot_b's body twist toward a target relative pose (servo) or toward contact (close)."""

    def __init__(self, geometry: DockGeometry, config: AlignerConfig = AlignerConfig(),
                 params: RobotParams = DEFAULT_ROBOT):
        self.geometry = geometry
        self.config = config
        self.params = params

    def servo(self, estimate: Pose2D, target: Pose2D, misalignment_bias_m: float = 0.0) -> ControlCommand:
        """Twist toward ``target`` (robot_b's pose in robot_a's frame); ``misalignment_bias_m`` shifts
        the target across the approach axis (fault injection: a deliberate miss)."""
        c = self.config
        tx, ty = self._biased(target, misalignment_bias_m)
        vx, vy = c.k_position * (tx - estimate.x), c.k_position * (ty - estimate.y)
        speed = math.hypot(vx, vy)
        if speed > c.max_speed_mps:
            vx, vy = vx * c.max_speed_mps / speed, vy * c.max_speed_mps / speed
        return self._command(estimate, vx, vy, wrap_angle(target.theta - estimate.theta))

    def close(self, estimate: Pose2D, misalignment_bias_m: float = 0.0) -> ControlCommand:
        """Twist toward contact at the closing speed, correcting misalignment and heading."""
        c = self.config
        ux, uy = self.geometry.outward
        tx, ty = self._biased(self.geometry.docked_offset, misalignment_bias_m)
        ex, ey = tx - estimate.x, ty - estimate.y
        along = ex * ux + ey * uy                      # negative while a gap is left
        cx, cy = ex - along * ux, ey - along * uy      # the misalignment part
        vx = c.k_position * cx - c.closing_speed_mps * ux
        vy = c.k_position * cy - c.closing_speed_mps * uy
        return self._command(estimate, vx, vy, wrap_angle(self.geometry.docked_offset.theta
                                                           - estimate.theta))

    def errors(self, estimate: Pose2D) -> DockErrors:
        return self.geometry.errors(estimate)

    def _biased(self, target: Pose2D, bias_m: float) -> tuple[float, float]:
        ux, uy = self.geometry.outward
        # Across the approach axis, in the sense of DockErrors.misalignment_m (+x for LATERAL,
        # +y for LONGITUDINAL): the outward vector turned by -90 deg.
        return target.x + uy * bias_m, target.y - ux * bias_m

    def _command(self, estimate: Pose2D, vx_a: float, vy_a: float, heading_error: float) -> ControlCommand:
        c, p = self.config, self.params
        wz = max(-c.max_turn_rate_rad_s, min(c.max_turn_rate_rad_s, c.k_heading * heading_error))
        cos_t, sin_t = math.cos(estimate.theta), math.sin(estimate.theta)
        bx, by = cos_t * vx_a + sin_t * vy_a, -sin_t * vx_a + cos_t * vy_a
        wheels = inverse_kinematics(bx, by, wz, p)
        if c.pwm_dead_zone > 0:
            w0 = p.no_load_speed_rad_s
            limit = (p.max_wheel_speed_rad_s - c.pwm_dead_zone * w0) / (1 - c.pwm_dead_zone)
            wheels = dead_zone_inverse(saturate_wheel_speeds(wheels, limit, p), c.pwm_dead_zone, w0)
        else:
            wheels = saturate_wheel_speeds(wheels, params=p)
        return ControlCommand(*forward_kinematics(wheels, p))
