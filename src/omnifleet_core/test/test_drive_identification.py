"""The off-line drive identification finds a known open-loop drive from its step response."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from omnifleet_core.control.drive_identification import (identify_drive, resample_increments,
                                                         step_excitation)
from omnifleet_core.geometry import Pose2D
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim.noise import load_noise_profile
from omnifleet_core.sim.plant import Plant

W0 = DEFAULT_ROBOT.no_load_speed_rad_s
PERIOD_S = 0.05


def _record(profile, seed=0):
    """The excitation on the plant in simulated time, measured as the host would: encoder angles at
    times offset from the command times (resampled)."""
    plant = Plant(Pose2D(), profile, seed=seed)
    commands = step_excitation(W0, PERIOD_S) + [(0.0, 0.0, 0.0)]
    angle_times, angles = [0.0], [np.zeros(3)]
    sub = PERIOD_S / 2
    for command in commands:
        plant.command(command)
        for _ in range(2):
            plant.step(sub)
            angle_times.append(angle_times[-1] + sub)
            angles.append(np.asarray(plant.encoder_counts(), float) * 2 * np.pi / DEFAULT_ROBOT.counts_per_rev)
    command_times = [k * PERIOD_S for k in range(len(commands))]
    return commands, command_times, resample_increments(command_times, angle_times, angles)


@pytest.mark.parametrize('tau_s, dead_zone', [(0.07, 0.10), (0.04, 0.05)])
def test_finds_the_plants_lag_and_dead_zone(tau_s, dead_zone):
    profile = dataclasses.replace(load_noise_profile('realistic'), motor_time_constant_s=tau_s,
                                  pwm_dead_zone=dead_zone)
    commands, times, increments = _record(profile)
    # Started from a wrong nominal model: the record, not the prior, decides.
    fit = identify_drive(commands, times, increments, W0, nominal_tau_s=0.0, nominal_dead_zone=0.2)
    assert abs(fit.tau_s - tau_s) <= 0.0051 and abs(fit.dead_zone - dead_zone) <= 0.0126, fit
    assert fit.rms_residual_rad < 0.5 * fit.nominal_rms_residual_rad, fit
    # The realistic profile's gain errors (5 %) are in the per-wheel gains, not in the lag.
    assert all(0.9 < g < 1.1 for g in fit.gains), fit


def test_excitation_spans_small_and_large_speeds():
    commands = np.abs(np.array(step_excitation(W0, PERIOD_S)))
    moving = commands[commands > 0] / W0
    assert moving.min() < 0.05 and moving.max() > 0.55


def test_a_record_without_measurements_is_refused():
    commands = step_excitation(W0, PERIOD_S)[:5]
    with pytest.raises(ValueError, match='no usable measurement'):
        identify_drive(commands, [0.05 * k for k in range(5)], [None] * 4, W0)
    with pytest.raises(ValueError, match='one command per time'):
        identify_drive(commands, [0.0, 0.05], [None], W0)
