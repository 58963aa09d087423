"""Simulated robot sensors on top of the plant: encoder frames, a z-axis gyro, a floor-code camera.

Attached to a ``FleetPlant``, they read its true sub-step trajectory after every ``step`` call
(``SubstepTrajectory``) and queue timestamped measurements (estimation/measurements.py) per robot:

* encoder frames: the cumulative counts at ``encoder_rate_hz`` (100 Hz, the STM32's state frames;
  0 for none, when the caller reads ``FleetPlant.encoder_counts`` itself), quantized like it;
* gyro at the profile's ``gyro_rate_hz``: each sample is the true mean yaw rate over its period plus
  a bias (turn-on value drawn uniformly from +-``gyro_turn_on_bias_rad_s``, then a random walk of
  ``gyro_bias_random_walk_rad_s_sqrt_s``) plus white noise of density
  ``gyro_noise_density_rad_s_sqrt_hz`` (sigma = density * sqrt(rate) per sample);
* fiducials: at ``fiducial_camera_rate_hz`` frames, when the robot centre is within
  ``fiducial_view_radius_m`` of a grid cell centre, the robot pose in that code's frame with Gaussian
  noise, missed with probability ``fiducial_dropout``, delivered ``fiducial_latency_s`` later.

Samples fall at fixed times (k / rate) and every sample draws the same random numbers whether the
robot sees anything or not, from streams separate from the plant's, so a seed gives the same
measurements however the plant is stepped, and the plant's own behaviour per seed is unchanged.
"""
from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

from omnifleet_core.estimation.fiducials import FiducialGrid
from omnifleet_core.estimation.measurements import (EncoderSample, FiducialSighting, GyroSample,
                                                    Measurement)
from omnifleet_core.sim.plant import FleetPlant, Plant, SubstepTrajectory

_EPS_S = 1e-9
_ORDER = {GyroSample: 0, EncoderSample: 1, FiducialSighting: 2}


def available_time(m: Measurement) -> float:
    """When a measurement reaches the robot's software [s]."""
    if isinstance(m, FiducialSighting) and m.t_available_s is not None:
        return m.t_available_s
    return m.t_s


def _interp(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (len(times), ...) at the times ``at`` (m,), clamped."""
    idx = np.clip(np.searchsorted(times, at, side='left'), 1, len(times) - 1)
    t0, t1 = times[idx - 1], times[idx]
    w = np.clip((at - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    return values[idx - 1] * (1.0 - w) + values[idx] * w


class FleetSensors:
    """The sensors of every robot of a ``FleetPlant``; measurements are collected with ``take``."""

    def __init__(self, fleet: FleetPlant, seed: int | None = None, encoder_rate_hz: float = 100.0,
                 gyro_means: bool = False):
        """``gyro_means``: the gyro samples are not queued one by one but summed per robot, for a
        caller that only needs their mean over its own period (:meth:`take_gyro_mean`: the mock
        bridge's imu message); the same samples, the same random draws."""
        if not (math.isfinite(encoder_rate_hz) and encoder_rate_hz >= 0):
            raise ValueError(f'encoder_rate_hz must be >= 0 (0: no encoder frames), '
                             f'got {encoder_rate_hz}')
        self.fleet = fleet
        self.profile = fleet.profile
        p = self.profile
        n = fleet.n
        seed = fleet.seed if seed is None else seed
        self._gyro_rng = np.random.default_rng([int(seed), 0x6759, 0])
        self._camera_rng = np.random.default_rng([int(seed), 0x6759, 1])
        self.gyro_bias_rad_s = self._gyro_rng.uniform(-1.0, 1.0, n) * p.gyro_turn_on_bias_rad_s
        self.grid = FiducialGrid(p.fiducial_grid_m)
        self.encoder_rate_hz = encoder_rate_hz
        self._miss_z = (NormalDist().inv_cdf(p.fiducial_dropout) if p.fiducial_dropout > 0
                        else -math.inf)
        t = fleet.time_s
        self._next = {'enc': math.floor(t * max(encoder_rate_hz, 1.0) + _EPS_S) + 1,
                      'gyro': math.floor(t * p.gyro_rate_hz + _EPS_S) + 1,
                      'cam': math.floor(t * p.fiducial_camera_rate_hz + _EPS_S) + 1}
        self._last_gyro_yaw = fleet.yaw_unwrapped_rad.copy()
        self._last_gyro_t = t
        self._queues: list[list[Measurement]] = [[] for _ in range(n)]
        # gyro_means: per robot, the sum of rate * period [rad] and of the periods [s] not yet taken.
        self._gyro_sums = (np.zeros(n), np.zeros(n)) if gyro_means else None
        self._count_scale = fleet.params.counts_per_rev / (2.0 * math.pi)
        fleet.substep_listeners.append(self._on_step)

    def detach(self) -> None:
        """Stop listening to the plant."""
        if self._on_step in self.fleet.substep_listeners:
            self.fleet.substep_listeners.remove(self._on_step)

    # Collection ---------------------------------------------------------------------------------
    def take(self, index: int, until_s: float | None = None) -> list[Measurement]:
        """Robot ``index``'s measurements available by ``until_s`` (default: now), in the order they
        become available (at equal times: gyro, then encoders, then fiducials); removed from the
        queue."""
        until = self.fleet.time_s if until_s is None else until_s
        queue = self._queues[index]
        ready = [m for m in queue if available_time(m) <= until + _EPS_S]
        self._queues[index] = [m for m in queue if available_time(m) > until + _EPS_S]
        ready.sort(key=lambda m: (available_time(m), _ORDER[type(m)]))
        return ready

    def take_gyro_mean(self, index: int) -> tuple[float, float] | None:
        """With ``gyro_means``: (mean measured yaw rate [rad/s], total period [s]) of robot
        ``index``'s gyro samples since the last call, or None when there were none."""
        angle, period = self._gyro_sums
        if not period[index] > 0:
            return None
        out = (float(angle[index] / period[index]), float(period[index]))
        angle[index] = period[index] = 0.0
        return out

    # Simulation ---------------------------------------------------------------------------------
    def _sample_times(self, key: str, rate_hz: float, t_end: float) -> np.ndarray:
        first = self._next[key]
        last = math.floor(t_end * rate_hz + _EPS_S)
        if last < first:
            return np.empty(0)
        self._next[key] = last + 1
        return np.arange(first, last + 1) / rate_hz

    def _on_step(self, tr: SubstepTrajectory) -> None:
        times = np.concatenate(([tr.t_start_s], tr.t_s))
        t_end = float(tr.t_s[-1])
        self._encoders(tr, times, t_end)
        self._gyro(tr, times, t_end)
        self._camera(tr, times, t_end)

    def _encoders(self, tr: SubstepTrajectory, times: np.ndarray, t_end: float) -> None:
        if self.encoder_rate_hz == 0:
            return
        at = self._sample_times('enc', self.encoder_rate_hz, t_end)
        if at.size == 0:
            return
        angles = np.concatenate((tr.start_wheel_angle_rad[None], tr.wheel_angle_rad))
        counts = _interp(times, angles, at) * self._count_scale          # (m, n, 3)
        if self.profile.encoder_quantization:
            counts = np.floor(counts)
        for j, t in enumerate(at):
            for i, queue in enumerate(self._queues):
                queue.append(EncoderSample(float(t), tuple(float(c) for c in counts[j, i])))

    def _gyro(self, tr: SubstepTrajectory, times: np.ndarray, t_end: float) -> None:
        p = self.profile
        at = self._sample_times('gyro', p.gyro_rate_hz, t_end)
        if at.size == 0:
            return
        yaw = _interp(times, np.concatenate((tr.start_yaw_unwrapped_rad[None], tr.yaw_unwrapped_rad)),
                      at)                                                 # (m, n)
        previous_t = np.concatenate(([self._last_gyro_t], at[:-1]))
        previous_yaw = np.concatenate((self._last_gyro_yaw[None], yaw[:-1]))
        period = at - previous_t
        true_rate = (yaw - previous_yaw) / period[:, None]
        draws = self._gyro_rng.normal(size=(at.size, yaw.shape[1], 2))
        walk = p.gyro_bias_random_walk_rad_s_sqrt_s * np.sqrt(period)[:, None] * draws[..., 0]
        bias = self.gyro_bias_rad_s[None] + np.cumsum(walk, axis=0)
        self.gyro_bias_rad_s = bias[-1].copy()
        white = p.gyro_noise_density_rad_s_sqrt_hz / np.sqrt(period)[:, None] * draws[..., 1]
        measured = true_rate + bias + white
        self._last_gyro_t = float(at[-1])
        self._last_gyro_yaw = yaw[-1].copy()
        if self._gyro_sums is not None:
            self._gyro_sums[0][:] += (measured * period[:, None]).sum(axis=0)
            self._gyro_sums[1][:] += period.sum()
            return
        for j, t in enumerate(at):
            for i, queue in enumerate(self._queues):
                queue.append(GyroSample(float(t), float(measured[j, i]), float(period[j])))

    def _camera(self, tr: SubstepTrajectory, times: np.ndarray, t_end: float) -> None:
        p = self.profile
        at = self._sample_times('cam', p.fiducial_camera_rate_hz, t_end)
        if at.size == 0:
            return
        x = _interp(times, np.concatenate((tr.start_x_m[None], tr.x_m)), at)
        y = _interp(times, np.concatenate((tr.start_y_m[None], tr.y_m)), at)
        yaw = _interp(times, np.concatenate((tr.start_yaw_unwrapped_rad[None], tr.yaw_unwrapped_rad)),
                      at)
        draws = self._camera_rng.normal(size=(at.size, x.shape[1], 4))
        s = self.grid.cell_size_m
        col, row = np.floor(x / s), np.floor(y / s)
        dx, dy = x - (col + 0.5) * s, y - (row + 0.5) * s
        seen = (np.hypot(dx, dy) <= p.fiducial_view_radius_m) & (draws[..., 3] >= self._miss_z)
        for j, i in zip(*np.nonzero(seen)):
            t = float(at[j])
            theta = math.remainder(float(yaw[j, i]), 2.0 * math.pi)
            noisy = (float(dx[j, i] + p.fiducial_position_sigma_m * draws[j, i, 0]),
                     float(dy[j, i] + p.fiducial_position_sigma_m * draws[j, i, 1]),
                     math.remainder(theta + p.fiducial_yaw_sigma_rad * float(draws[j, i, 2]),
                                    2 * math.pi))
            self._queues[i].append(FiducialSighting(t, int(col[j, i]), int(row[j, i]), *noisy,
                                                    t_available_s=t + p.fiducial_latency_s))


class RobotSensors:
    """The sensors of a single-robot ``Plant``."""

    def __init__(self, plant: Plant, seed: int | None = None, encoder_rate_hz: float = 100.0):
        self.fleet_sensors = FleetSensors(plant.fleet, seed, encoder_rate_hz)

    @property
    def gyro_bias_rad_s(self) -> float:
        """The gyro's current true bias [rad/s] (ground truth, for evaluation)."""
        return float(self.fleet_sensors.gyro_bias_rad_s[0])

    def take(self, until_s: float | None = None) -> list[Measurement]:
        return self.fleet_sensors.take(0, until_s)

    def detach(self) -> None:
        self.fleet_sensors.detach()
