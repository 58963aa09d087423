"""Noise profiles of the plant simulator, read from ``config/noise_profiles.yaml``."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

PROFILES_FILE = Path(__file__).resolve().parent.parent / 'config' / 'noise_profiles.yaml'


@dataclass(frozen=True)
class NoiseProfile:
    """Non-idealities of one robot's drive. See the YAML file for what each field means."""

    name: str
    motor_time_constant_s: float = 0.0
    pwm_dead_zone: float = 0.0
    motor_gain_error: float = 0.0
    wheel_radius_error: float = 0.0
    slip_sigma: float = 0.0
    encoder_quantization: bool = False
    # z-axis gyro (sim/sensors.py): sample rate, white noise, turn-on bias bound, bias random walk.
    gyro_rate_hz: float = 200.0
    gyro_noise_density_rad_s_sqrt_hz: float = 0.0
    gyro_turn_on_bias_rad_s: float = 0.0
    gyro_bias_random_walk_rad_s_sqrt_s: float = 0.0
    # Floor fiducials at the grid cell centres, seen by a downward camera at the robot centre.
    fiducial_grid_m: float = 0.5
    fiducial_view_radius_m: float = 0.03
    fiducial_camera_rate_hz: float = 30.0
    fiducial_position_sigma_m: float = 0.0
    fiducial_yaw_sigma_rad: float = 0.0
    fiducial_latency_s: float = 0.0
    fiducial_dropout: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type in ('float', float):
                if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                    raise ValueError(f'noise profile {self.name!r}: {f.name} must be a finite number '
                                     f'>= 0, got {value!r}')
        if self.pwm_dead_zone >= 1:
            raise ValueError(f'noise profile {self.name!r}: pwm_dead_zone must be < 1')
        for name in ('gyro_rate_hz', 'fiducial_grid_m', 'fiducial_camera_rate_hz'):
            if getattr(self, name) <= 0:
                raise ValueError(f'noise profile {self.name!r}: {name} must be > 0')
        if self.fiducial_dropout >= 1:
            raise ValueError(f'noise profile {self.name!r}: fiducial_dropout must be < 1')


def _read(path: Path) -> dict:
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected a mapping of profile names to settings')
    return data


def noise_profile_names(path: Path = PROFILES_FILE) -> list[str]:
    """The names of the profiles defined in the file."""
    return sorted(_read(path))


def load_noise_profile(name: str, path: Path = PROFILES_FILE) -> NoiseProfile:
    """Load the profile ``name``; unknown names and unknown keys are errors that list what exists."""
    data = _read(path)
    if name not in data:
        raise ValueError(f'unknown noise profile {name!r}; known: {", ".join(sorted(data))}')
    entry = data[name] or {}
    known = {f.name for f in dataclasses.fields(NoiseProfile)} - {'name'}
    unknown = set(entry) - known
    if unknown:
        raise ValueError(f'noise profile {name!r} in {path}: unknown keys {sorted(unknown)}; '
                         f'known: {sorted(known)}')
    return NoiseProfile(name=name, **entry)
