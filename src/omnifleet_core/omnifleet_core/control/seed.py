"""The seed report's go-to-pose controller (section 5.1, Fig. 5.1), faithfully; the baseline.

Each 50 ms tick, with the current target waypoint (x_goal, y_goal, theta_goal):
    S       = sqrt((x_goal - x)^2 + (y_goal - y)^2)                       (5.1)
    if S < S_th: switch to the next waypoint (multi-waypoint mode) or halt (last waypoint)
    alpha_d = atan2(y_goal - y, x_goal - x)
    psi     = alpha_d - theta
    v_body  = (V cos psi, V sin psi)
    omega   = PID(theta_goal - theta)
and eq. (5.2) turns (V cos psi, V sin psi, omega) into wheel speeds.

Details the report leaves open are fixed here and stated:
  * the threshold S_th of the last waypoint is the goal's position tolerance;
  * on the last waypoint V is capped at S / approach_time_s so that the robot can settle inside a
    tolerance smaller than one tick's travel, but never below ``min_approach_speed_mps`` (0.06 m/s by
    default): a real drive has a PWM dead zone (10 % duty, about 0.033 m/s at the rim), and a slower
    command would leave the robot crawling, or stalled, just outside the tolerance. At 0.06 m/s every
    direction of travel keeps at least one wheel above the dead zone (the largest wheel carries at least
    cos 30 deg of the speed) and one tick moves 3 mm, well inside the default 10 mm tolerance;
  * after halting, the heading PID keeps turning the robot until its heading is within the heading
    tolerance, at a turn rate of at least ``min_turn_rate_rad_s`` (0.4 rad/s: 1.4 rad/s at the wheels,
    above the dead zone) so that the last few hundredths of a radian do not stall in the dead zone;
  * timed waypoints (``earliest_arrival_s``, from the fleet planner; not in the report): the robot does
    not switch past waypoint i before its earliest arrival time, and while it is early its speed toward
    waypoint i is V = S / (time left), bounded below by the minimum approach speed (it then waits at
    the waypoint, holding its heading).
"""
from __future__ import annotations

import math

from omnifleet_core.control.base import ControlCommand, ControlStatus, WaypointController, register
from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.kinematics import saturate_twist
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


class PID:
    """A textbook PID on an error signal, with the measured dt and an integral clamp."""

    def __init__(self, kp: float, ki: float, kd: float, integral_limit: float = 1.0):
        self.kp, self.ki, self.kd = kp, ki, kd
        self.integral_limit = integral_limit
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.previous: float | None = None

    def update(self, error: float, dt_s: float) -> float:
        if dt_s <= 0:
            return self.kp * error
        self.integral = max(-self.integral_limit,
                            min(self.integral_limit, self.integral + error * dt_s))
        derivative = 0.0 if self.previous is None else (error - self.previous) / dt_s
        self.previous = error
        return self.kp * error + self.ki * self.integral + self.kd * derivative


class SeedController(WaypointController):
    """Go-to-pose with waypoint switching at S < S_th and a PID on heading."""

    name = 'seed'

    def __init__(self, params: RobotParams = DEFAULT_ROBOT, switch_threshold_m: float = 0.03,
                 kp: float = 2.0, ki: float = 0.1, kd: float = 0.05, max_turn_rate_rad_s: float = 2.0,
                 approach_time_s: float = 0.5, min_approach_speed_mps: float = 0.06,
                 min_turn_rate_rad_s: float = 0.4):
        super().__init__(params)
        if switch_threshold_m <= 0:
            raise ValueError(f'switch_threshold_m must be > 0, got {switch_threshold_m}')
        self.switch_threshold_m = switch_threshold_m
        self.max_turn_rate_rad_s = max_turn_rate_rad_s
        self.approach_time_s = approach_time_s
        if min_approach_speed_mps < 0 or min_turn_rate_rad_s < 0:
            raise ValueError('min_approach_speed_mps and min_turn_rate_rad_s must be >= 0')
        self.min_approach_speed_mps = min_approach_speed_mps
        self.min_turn_rate_rad_s = min_turn_rate_rad_s
        self.pid = PID(kp, ki, kd)
        self._halted = False

    def _on_start(self) -> None:
        self.pid.reset()
        self._halted = False

    def _earliest(self, index: int) -> float:
        """Earliest arrival time [s] at waypoint ``index`` (0 when the goal is not timed)."""
        return self.earliest_arrival_s[index] if self.earliest_arrival_s else 0.0

    def update(self, pose: Pose2D, t_s: float, dt_s: float) -> tuple[ControlCommand, ControlStatus]:
        last = len(self.waypoints) - 1
        goal = self.waypoints[self.index]
        s = pose.distance_to(goal)
        while (self.index < last and s < self.switch_threshold_m
               and t_s >= self._earliest(self.index)):
            self.index += 1
            goal = self.waypoints[self.index]
            s = pose.distance_to(goal)
        heading_error = wrap_angle(goal.theta - pose.theta)
        omega = self.pid.update(heading_error, dt_s)
        omega = max(-self.max_turn_rate_rad_s, min(self.max_turn_rate_rad_s, omega))
        early = t_s < self._earliest(self.index)
        if self.index == last and not early and (self._halted or s < self.position_tolerance_m):
            self._halted = True
            done = abs(heading_error) < self.heading_tolerance_rad
            if done:
                return ControlCommand(), self.status(pose, True)
            if abs(omega) < self.min_turn_rate_rad_s:
                omega = math.copysign(self.min_turn_rate_rad_s, heading_error)
            (_, _, wz), _ = saturate_twist(0.0, 0.0, omega, self.params)
            return ControlCommand(0.0, 0.0, wz), self.status(pose, False)
        threshold = self.position_tolerance_m if self.index == last else self.switch_threshold_m
        if early and s < threshold:
            # Arrived before the waypoint's time: wait there, holding the heading.
            return ControlCommand(0.0, 0.0, omega), self.status(pose, False)
        speed = self.max_speed_mps
        if self.index == last:
            speed = min(speed, max(self.min_approach_speed_mps, s / self.approach_time_s))
        if early:
            speed = min(speed, max(self.min_approach_speed_mps,
                                   s / (self._earliest(self.index) - t_s)))
        alpha_d = math.atan2(goal.y - pose.y, goal.x - pose.x)
        psi = alpha_d - pose.theta
        (vx, vy, wz), _ = saturate_twist(speed * math.cos(psi), speed * math.sin(psi), omega,
                                         self.params)
        return ControlCommand(vx, vy, wz), self.status(pose, False)


register('seed', SeedController)
