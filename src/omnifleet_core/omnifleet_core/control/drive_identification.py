"""Off-line identification of the wheel drive a host sees: lag and dead zone from a step response.

The tracker compensates a first-order motor lag and a PWM dead zone (control/drive_model.py). On a
robot whose MCU closes the wheel-speed loop (the firmware's PID, firmware/src/logic/controller.c) the
host commands speeds, not duties, and what it sees is the closed loop: a lag made of the PID's
response, the 100 Hz control step and the link's delay, and no dead zone once the integrator has
wound up. This module finds that model from a recorded excitation, with the same bank of candidate
models the tracker uses on line (``DriveIdentifier``) run over the whole record with no forgetting.

Use: ``step_excitation()`` gives the wheel-speed commands to hold for one control period each; record
the commands' send times and the wheel angles with their measurement times; ``resample_increments``
turns that into per-period increments; ``identify_drive`` fits. Angles in rad, speeds in rad/s, times
in s.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from omnifleet_core.control.drive_model import GAIN_RANGE, DriveIdentifier

# The candidate grid: lags of 0-200 ms in 5 ms steps, dead zones of 0-0.2 in steps of 0.0125.
TAUS_S = tuple(round(0.005 * k, 3) for k in range(41))
ZONES = tuple(round(0.0125 * k, 4) for k in range(17))


@dataclass(frozen=True)
class IdentifiedDrive:
    """The best model of the record and how well it and the given nominal one explain it."""

    tau_s: float
    dead_zone: float
    gains: tuple[float, float, float]
    rms_residual_rad: float             # per period and wheel, best model
    nominal_rms_residual_rad: float     # the same for the nominal model the fit started from
    samples: int


def step_excitation(no_load_speed_rad_s: float, period_s: float = 0.05, seed: int = 1,
                    amplitudes: Sequence[float] = (0.03, 0.06, 0.1, 0.15, 0.25, 0.4, 0.6, 0.8),
                    hold_s: float = 0.6, rest_s: float = 0.4) -> list[tuple[float, float, float]]:
    """Wheel-speed commands [rad/s], one per control period: for each amplitude (a fraction of the
    no-load speed; the small ones lie inside a typical open-loop dead zone) two steps of random sign
    and 70-100 % of it on each wheel, then a rest at zero."""
    rng = np.random.default_rng(seed)
    hold, rest = int(round(hold_s / period_s)), int(round(rest_s / period_s))
    commands = []
    for amplitude in amplitudes:
        for _ in range(2):
            step = tuple(float(rng.choice((-1.0, 1.0)) * amplitude * no_load_speed_rad_s
                               * rng.uniform(0.7, 1.0)) for _ in range(3))
            commands += [step] * hold
        commands += [(0.0, 0.0, 0.0)] * rest
    return commands


def resample_increments(command_times_s: Sequence[float], angle_times_s: Sequence[float],
                        angles_rad: Sequence[Sequence[float]]) -> list[np.ndarray | None]:
    """Each wheel's turn between consecutive command times, from angles measured at other times
    (linear interpolation; None for an interval not covered by measurements)."""
    t = np.asarray(angle_times_s, dtype=float)
    a = np.asarray(angles_rad, dtype=float)
    out: list[np.ndarray | None] = []
    for t0, t1 in zip(command_times_s, command_times_s[1:]):
        if len(t) < 2 or t0 < t[0] or t1 > t[-1]:
            out.append(None)
            continue
        at = [np.array([np.interp(x, t, a[:, k]) for k in range(3)]) for x in (t0, t1)]
        out.append(at[1] - at[0])
    return out


def identify_drive(commands: Sequence[Sequence[float]], command_times_s: Sequence[float],
                   increments: Sequence[np.ndarray | None], no_load_speed_rad_s: float,
                   nominal_tau_s: float = 0.0, nominal_dead_zone: float = 0.0) -> IdentifiedDrive:
    """The (lag, dead zone) of the grid whose prediction of ``increments`` (command i held from
    ``command_times_s[i]`` to ``[i + 1]``) has the least squared error over the whole record."""
    if not len(commands) == len(command_times_s) == len(increments) + 1:
        raise ValueError('identify_drive: need one command per time and one increment per interval')
    bank = DriveIdentifier(no_load_speed_rad_s, nominal_tau_s, nominal_dead_zone, forgetting=1.0,
                           taus_s=TAUS_S, zones=ZONES)
    for command, t0, t1, measured in zip(commands, command_times_s, command_times_s[1:], increments):
        bank.observe(np.asarray(command, dtype=float), measured, t1 - t0)
    if bank.samples == 0:
        raise ValueError('identify_drive: no usable measurement in the record')
    best = int(np.argmin(bank.cost))
    gains = np.clip(bank.num[best] / bank.den[best], *GAIN_RANGE)
    rms = np.sqrt(bank.cost / (3 * bank.samples))
    return IdentifiedDrive(float(bank.taus[best]), float(bank.zones[best]),
                           tuple(float(g) for g in gains), float(rms[best]), float(rms[bank.nominal]),
                           bank.samples)
