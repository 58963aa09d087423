"""On-line identification of the wheel drive: motor lag, PWM dead zone and per-wheel gain.

The tracker inverts a drive model (control/tracker.py): each wheel's speed follows
    target = g_i * w0 * sign(d) * max(0, |d| - z) / (1 - z),   d = command / w0,
with a first-order lag of time constant tau. It is told nominal tau and z (the noise profile's, or the
robot's datasheet values); the robot it drives may differ. ``DriveIdentifier`` keeps a bank of
candidate models on a grid of (tau, z) around the nominal ones, each with its own per-wheel gain
estimate (recursive least squares with forgetting), runs them all on the commands actually sent and
compares each one's predicted wheel angle increments with the measured ones (from the pose
increments). The model with the smallest exponentially forgotten squared prediction error is used,
with hysteresis (a switch needs ``min_samples`` measurements, a cost below ``switch_ratio`` times the
current model's and an absolute margin ``min_evidence_rad2``), starting from the nominal model; the
gains come from the chosen model.
"""
from __future__ import annotations

import numpy as np

DEFAULT_TAUS_S = (0.0, 0.02, 0.04, 0.055, 0.07, 0.085, 0.1, 0.13, 0.16, 0.2)
DEFAULT_ZONES = (0.0, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.2, 0.25)
# Range of the per-wheel gain estimates: a wheel at a quarter of its nominal speed (a weak battery, a
# dragging load) is still a gain, not a dead zone; below that the drive is failing.
GAIN_RANGE = (0.25, 1.5)
# Held: every wheel commanded beyond the largest dead zone of the bank by this much turns by less
# than HELD_FRACTION of the chosen model's prediction.
HELD_DUTY_MARGIN = 0.1
HELD_FRACTION = 0.05


def _clip_gains(gains: np.ndarray) -> np.ndarray:
    """``np.clip(gains, *GAIN_RANGE)`` (the same values) without np.clip's Python-level dispatch."""
    return np.minimum(np.maximum(gains, GAIN_RANGE[0]), GAIN_RANGE[1])


class DriveIdentifier:
    """A bank of (tau, dead zone) models with per-wheel gains; see the module docstring."""

    def __init__(self, no_load_speed_rad_s: float, tau_s: float, dead_zone: float,
                 identify: bool = True, forgetting: float = 0.995, switch_ratio: float = 0.6,
                 prior_weight: float = 0.1, min_samples: int = 10,
                 min_evidence_rad2: float = 5e-4,
                 taus_s: tuple[float, ...] = DEFAULT_TAUS_S, zones: tuple[float, ...] = DEFAULT_ZONES):
        self.w0 = no_load_speed_rad_s
        if identify:
            taus = sorted(set(taus_s) | {tau_s})
            zs = sorted(set(z for z in zones if z < 0.9) | {dead_zone})
        else:
            taus, zs = [tau_s], [dead_zone]
        grid = [(t, z) for t in taus for z in zs]
        self.taus = np.array([t for t, _ in grid])
        self.zones = np.array([z for _, z in grid])
        self.nominal = grid.index((tau_s, dead_zone))
        self.best = self.nominal
        self.forgetting = forgetting
        self.switch_ratio = switch_ratio
        self.min_samples = min_samples
        self.min_evidence_rad2 = min_evidence_rad2
        m = len(grid)
        self.speed = np.zeros((m, 3))            # each model's (unit-gain) wheel speed [rad/s]
        self.num = np.full((m, 3), prior_weight)  # gain RLS: prior gain 1 with this weight [rad^2]
        self.den = np.full((m, 3), prior_weight)
        self.cost = np.zeros(m)
        # Per-model constants of observe() (the bank's columns, a tau of 0 divided as 1: its decay is
        # then taken as 0), computed once: observe runs every control tick of every robot.
        self._z = self.zones[:, None]
        self._one_minus_z = 1.0 - self._z
        self._tau = self.taus[:, None]
        self._lagged = self._tau > 0
        self._tau_safe = np.where(self._lagged, self._tau, 1.0)
        self._held_duty = float(np.max(self.zones)) + HELD_DUTY_MARGIN
        self.samples = 0
        self.held = False
        self.held_samples = 0        # measurements ignored because the robot was held

    @property
    def tau_s(self) -> float:
        return float(self.taus[self.best])

    @property
    def dead_zone(self) -> float:
        return float(self.zones[self.best])

    @property
    def gains(self) -> np.ndarray:
        return _clip_gains(self.num[self.best] / self.den[self.best])

    def assume_at_rest(self) -> None:
        """The wheels are (now) standing still: a new run starts."""
        self.speed[:] = 0.0

    def observe(self, command_rad_s: np.ndarray, measured_rad: np.ndarray | None, dt_s: float) -> None:
        """The motors were held at ``command_rad_s`` for ``dt_s`` [s] and turned by ``measured_rad``
        (None when no measurement is usable: the models still advance)."""
        if dt_s <= 0:
            return
        duty = np.minimum(np.maximum(np.asarray(command_rad_s, dtype=float) / self.w0, -1.0),
                          1.0)[None, :]
        target = np.sign(duty) * np.maximum(0.0, np.abs(duty) - self._z) / self._one_minus_z * self.w0
        tau = self._tau
        decay = np.where(self._lagged, np.exp(-dt_s / self._tau_safe), 0.0)
        predicted = target * dt_s + (self.speed - target) * tau * (1.0 - decay)
        self.speed = target + (self.speed - target) * decay
        if measured_rad is None:
            return
        measured = np.asarray(measured_rad, dtype=float)[None, :]
        if self._update_held(duty[0], measured[0], predicted[self.best]):
            # Wheels that stand still under commands above every dead zone are held (a wall, the
            # bridge's watchdog stopping a robot whose commands come late, a lost link): that says
            # nothing of the drive, and learning from it found 200 ms and a 20 % dead zone, which
            # the tracker then over-drove into the racks. They are at rest until they move again.
            self.speed[:] = 0.0
            self.held_samples += 1
            return
        gains = _clip_gains(self.num / self.den)
        residual = measured - gains * predicted
        # A re-localised pose (a jump) is no measurement of the wheels.
        best_pred = predicted[self.best]
        if (np.abs(residual[self.best]) > 0.5 * np.abs(best_pred) + 0.02).any():
            return
        self.cost = self.forgetting * self.cost + (residual ** 2).sum(axis=1)
        excited = np.abs(predicted) > 0.03
        lam = self.forgetting
        self.num = np.where(excited, lam * self.num + measured * predicted, self.num)
        self.den = np.where(excited, lam * self.den + predicted ** 2, self.den)
        self.samples += 1
        candidate = int(self.cost.argmin())
        if (candidate != self.best and self.samples >= self.min_samples
                and self.cost[candidate] < self.switch_ratio * self.cost[self.best]
                and self.cost[self.best] - self.cost[candidate] > self.min_evidence_rad2):
            self.best = candidate

    def _update_held(self, duty: np.ndarray, measured: np.ndarray, predicted: np.ndarray) -> bool:
        """Whether the wheels are held now: it starts when the driven wheels (beyond every dead zone)
        stand still, and ends when driven wheels turn or any wheel turns by 0.01 rad in a tick."""
        driven = np.abs(duty) > self._held_duty
        if driven.any():
            self.held = bool((np.abs(measured[driven])
                              < HELD_FRACTION * np.abs(predicted[driven])).all())
        elif (np.abs(measured) > 0.01).any():
            self.held = False
        return self.held

    def describe(self) -> str:
        g = ', '.join(f'{v:.3f}' for v in self.gains)
        return f'tau {self.tau_s * 1000:.0f} ms, dead zone {self.dead_zone:.3f}, gains [{g}]'


def dead_zone_command(linear_rad_s: np.ndarray, dead_zone: float, no_load_speed_rad_s: float,
                      band_rad_s: float = 0.05) -> np.ndarray:
    """Invert the PWM dead zone per wheel: the command whose steady speed is ``linear_rad_s``
    (w_cmd = sign(w)(z w0 + (1 - z)|w|); linear through zero inside +-band_rad_s)."""
    z, w0 = dead_zone, no_load_speed_rad_s
    linear = np.asarray(linear_rad_s, dtype=float)
    if z <= 0:
        return linear.copy()
    mag = np.abs(linear)
    out = np.sign(linear) * (z * w0 + (1 - z) * mag)
    band = mag < band_rad_s
    out[band] = linear[band] * (z * w0 + (1 - z) * band_rad_s) / band_rad_s
    return out


def usable_wheel_speed(limit_rad_s: float, dead_zone: float, no_load_speed_rad_s: float) -> float:
    """Largest linearised wheel speed whose dead-zone-inverted command stays within ``limit_rad_s``."""
    return (limit_rad_s - dead_zone * no_load_speed_rad_s) / (1.0 - dead_zone)

