"""Kiwi-drive kinematics: the seed report's eq. (5.2) and its exact inverse.

Inverse kinematics maps a body twist (vx, vy [m/s] in the body frame, wz [rad/s]) to the three wheel
angular speeds [rad/s]:

    [phi1', phi2', phi3'] = (1/r) [[1, 0, L], [-1/2, sqrt(3)/2, L], [-1/2, -sqrt(3)/2, L]] [vx, vy, wz]

Forward kinematics is the matrix's exact inverse.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams

_S = math.sqrt(3.0) / 2.0


def wheel_matrix(wheel_base_m: float) -> np.ndarray:
    """The 3x3 matrix of eq. (5.2) without the 1/r factor: rim speeds [m/s] = M @ twist."""
    L = wheel_base_m
    return np.array([[1.0, 0.0, L], [-0.5, _S, L], [-0.5, -_S, L]])


def inverse_kinematics(vx: float, vy: float, wz: float,
                       params: RobotParams = DEFAULT_ROBOT) -> np.ndarray:
    """Wheel angular speeds [rad/s] for a body twist (vx, vy [m/s], wz [rad/s])."""
    L, r = params.wheel_base_m, params.wheel_radius_m
    return np.array([(vx + L * wz) / r,
                     (-0.5 * vx + _S * vy + L * wz) / r,
                     (-0.5 * vx - _S * vy + L * wz) / r])


def forward_kinematics(wheel_speeds: Sequence[float],
                       params: RobotParams = DEFAULT_ROBOT) -> tuple[float, float, float]:
    """Body twist (vx, vy [m/s], wz [rad/s]) from wheel angular speeds [rad/s] (or, equally, a body
    displacement (dx, dy [m], dtheta [rad]) from wheel angle increments [rad])."""
    r, L = params.wheel_radius_m, params.wheel_base_m
    w1, w2, w3 = wheel_speeds
    u1, u2, u3 = r * float(w1), r * float(w2), r * float(w3)
    return ((2.0 * u1 - u2 - u3) / 3.0, (u2 - u3) / (2.0 * _S), (u1 + u2 + u3) / (3.0 * L))


def saturate_wheel_speeds(wheel_speeds: Sequence[float],
                          limit_rad_s: float | None = None,
                          params: RobotParams = DEFAULT_ROBOT) -> np.ndarray:
    """Scale all three wheel speeds by one factor so that none exceeds the limit [rad/s].

    One common factor keeps the ratio between the wheels, hence the direction of motion and the ratio
    of translation to rotation; only the speed drops.
    """
    limit = params.max_wheel_speed_rad_s if limit_rad_s is None else limit_rad_s
    w = np.asarray(wheel_speeds, dtype=float)
    peak = float(np.max(np.abs(w)))
    if peak > limit:
        return w * (limit / peak)
    return w.copy()


def saturate_twist(vx: float, vy: float, wz: float,
                   params: RobotParams = DEFAULT_ROBOT) -> tuple[tuple[float, float, float], float]:
    """Scale a body twist so its wheel speeds respect the limit; returns (twist, scale in (0, 1])."""
    w = inverse_kinematics(vx, vy, wz, params)
    peak = float(np.max(np.abs(w)))
    scale = 1.0 if peak <= params.max_wheel_speed_rad_s else params.max_wheel_speed_rad_s / peak
    return (vx * scale, vy * scale, wz * scale), scale
