"""The seed report's go-to-pose controller (section 5.1, Fig. 5.1), faithfully; the baseline.

Each 50 ms tick, with the current target waypoint (x_goal, y_goal, theta_goal):
    S       = sqrt((x_goal - x)^2 + (y_goal - y)^2)                       (5.1)
    if S < S_th: switch to the next waypoint (multi-waypoint mode) or halt (last waypoint)
    alpha_d = atan2(y_goal - y, x_goal - x)
    psi     = alpha_d - theta
    v_body  = (V cos psi, V sin psi)
    omega   = PID(theta_goal - theta)
and eq. (5.2) turns (V cos psi, V sin psi, omega) into wheel speeds.

Two details the report leaves open are fixed here and stated: the threshold S_th of the last waypoint
is the goal's position tolerance, and on the last waypoint V is capped at S / approach_time_s so that
the robot can settle inside a tolerance smaller than one tick's travel; after halting, the heading PID
keeps turning the robot until its heading is within the heading tolerance.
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
                 approach_time_s: float = 0.5):
        super().__init__(params)
        if switch_threshold_m <= 0:
            raise ValueError(f'switch_threshold_m must be > 0, got {switch_threshold_m}')
        self.switch_threshold_m = switch_threshold_m
        self.max_turn_rate_rad_s = max_turn_rate_rad_s
        self.approach_time_s = approach_time_s
        self.pid = PID(kp, ki, kd)
        self._halted = False

    def _on_start(self) -> None:
        self.pid.reset()
        self._halted = False

    def update(self, pose: Pose2D, t_s: float, dt_s: float) -> tuple[ControlCommand, ControlStatus]:
        last = len(self.waypoints) - 1
        goal = self.waypoints[self.index]
        s = pose.distance_to(goal)
        while self.index < last and s < self.switch_threshold_m:
            self.index += 1
            goal = self.waypoints[self.index]
            s = pose.distance_to(goal)
        heading_error = wrap_angle(goal.theta - pose.theta)
        omega = self.pid.update(heading_error, dt_s)
        omega = max(-self.max_turn_rate_rad_s, min(self.max_turn_rate_rad_s, omega))
        if self.index == last and (self._halted or s < self.position_tolerance_m):
            self._halted = True
            done = abs(heading_error) < self.heading_tolerance_rad
            if done:
                return ControlCommand(), self.status(pose, True)
            (_, _, wz), _ = saturate_twist(0.0, 0.0, omega, self.params)
            return ControlCommand(0.0, 0.0, wz), self.status(pose, False)
        speed = self.max_speed_mps
        if self.index == last:
            speed = min(speed, s / self.approach_time_s)
        alpha_d = math.atan2(goal.y - pose.y, goal.x - pose.x)
        psi = alpha_d - pose.theta
        (vx, vy, wz), _ = saturate_twist(speed * math.cos(psi), speed * math.sin(psi), omega,
                                         self.params)
        return ControlCommand(vx, vy, wz), self.status(pose, False)


register('seed', SeedController)
