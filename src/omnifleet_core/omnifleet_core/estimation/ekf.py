"""Localization filter: an extended Kalman filter fusing wheel encoders, a z-axis gyro and floor
fiducials into the robot's pose in the map frame, with the gyro bias and the three wheel-radius
scale factors estimated online.

State (10), map frame:
    x, y [m], theta [rad]        the robot's pose (base_link in map)
    b [rad/s]                     gyro bias (gyro = true yaw rate + b + white noise)
    k1, k2, k3                    wheel radius scale factors (true radius = k_i * nominal radius)
    e1, e2, e3 [rad]              encoder quantization error of each wheel's latest reading
                                  (true wheel angle - counts * 2 pi / counts_per_rev - half a count)

Each encoder reading (an *epoch*, e.g. every 10 ms) propagates the state with the count increments:
the wheel angle increments dphi = dn * q + e_new - e_old (the quantization error does not accumulate:
it is a state, redrawn only when a wheel's count changes), rim displacements u_i = r k_i dphi_i, slip
as white noise on each rim displacement with variance slip_variance_rate_s * u_i^2 / dt (it grows
with speed, and is zero at standstill), the body displacement by the forward kinematics (seed
eq. 5.2 inverted) and the pose along the exact arc. The gyro, integrated over the same interval,
then measures the rotation of that interval plus b * dt: a measurement of theta_now - theta_before
(the heading at the interval's start is kept as a clone in the state for that update, so the gyro's
noise and the slip stay independent and the covariance stays exact to first order). This one model
gives the bias at standstill (no counts change, so the rotation is known to be zero) and online, and
the radius scales from the gyro-against-encoder rotation while driving (and from the fiducials).

A fiducial sighting (the robot's pose in a known code's frame, taken ``latency`` ago) is applied at
the epoch just before its frame time, shifted by the fraction of that interval's motion, inside a
chi-square gate on its Mahalanobis distance (an outlier 0.3 m off is rejected), and the later epochs
are propagated again from their stored inputs (a state history buffer of ``history_s``).

Two details keep the estimate unbiased with whole-count encoders: a wheel whose count did not change
may still creep by less than a count (``_creep_variance``), and the Jacobian with respect to the
radius scales is evaluated at recent mean wheel speeds rather than at this interval's quantized
counts (``_regressor``).

References: Roumeliotis and Burdick, "Stochastic cloning: a generalized framework for processing
relative state measurements" (ICRA 2002); Thrun, Burgard and Fox, Probabilistic Robotics (2005),
ch. 3 and 7, for the EKF and gating.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from omnifleet_core.estimation.fiducials import FiducialGrid
from omnifleet_core.estimation.measurements import (EncoderSample, FiducialSighting, GyroSample,
                                                    Measurement)
from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams

IX, IY, ITH, IB = 0, 1, 2, 3
IK = slice(4, 7)
IE = slice(7, 10)
N_STATE = 10
_S3 = math.sqrt(3.0)
_EPS_S = 1e-9
# Chi-square quantile, 3 degrees of freedom, 99.9 %.
CHI2_3DOF_999 = 16.266
# Readings over which the radius-scale regressor averages the wheel speeds (see _regressor).
REGRESSOR_WINDOW = 8
# A wheel whose increment differs from the window's by more than this many counts is changing speed.
REGRESSOR_SWITCH_COUNTS = 3.0


@dataclass(frozen=True)
class LocalizationConfig:
    """The filter's noise model and priors (SI units). Defaults: the realistic profile's sensors."""

    params: RobotParams = DEFAULT_ROBOT
    # Slip: white noise on each rim displacement, variance slip_variance_rate_s * speed^2 * dt.
    # 0.015^2 * 1 ms: 1.5 % per millisecond of travel, the plant's slip model.
    slip_variance_rate_s: float = 0.015 ** 2 * 0.001
    encoder_quantized: bool = True
    gyro_noise_density_rad_s_sqrt_hz: float = 8.7266e-5
    gyro_bias_random_walk_rad_s_sqrt_s: float = 1.0e-4
    # Priors at start: pose (known start), gyro bias (+-0.5 deg/s turn-on), radius scales (+-1 %).
    position_sigma_m: float = 0.001
    heading_sigma_rad: float = 0.001
    gyro_bias_sigma_rad_s: float = 0.01
    radius_scale_sigma: float = 0.01
    radius_scale_random_walk_per_sqrt_s: float = 0.0
    fiducial_grid_m: float = 0.5
    fiducial_position_sigma_m: float = 0.001
    fiducial_yaw_sigma_rad: float = 3.4907e-3
    gate_chi2: float = CHI2_3DOF_999
    history_s: float = 1.0
    # Sightings older than this (behind the latest encoder reading) are dropped as too old [s].
    max_delay_s: float = 0.5
    # A gyro interval not covered by samples is bridged with the last rate, with this uncertainty.
    gyro_gap_rate_sigma_rad_s: float = 0.05
    # Re-localization: two gated-out sightings of different codes, at most relocalize_window_s
    # apart, that agree with each other on the motion between them (within relocalize_position_m
    # plus relocalize_position_per_m of the distance, and relocalize_heading_rad) show that the
    # filter is lost, not the codes: the pose is reset to the newer one.
    relocalize_window_s: float = 10.0
    relocalize_position_m: float = 0.02
    relocalize_position_per_m: float = 0.02
    relocalize_heading_rad: float = 0.02

    def __post_init__(self) -> None:
        for name in ('slip_variance_rate_s', 'gyro_noise_density_rad_s_sqrt_hz',
                     'gyro_bias_random_walk_rad_s_sqrt_s', 'radius_scale_random_walk_per_sqrt_s',
                     'gyro_gap_rate_sigma_rad_s', 'relocalize_position_per_m'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'LocalizationConfig.{name} must be finite and >= 0, got {value!r}')
        for name in ('position_sigma_m', 'heading_sigma_rad', 'gyro_bias_sigma_rad_s',
                     'radius_scale_sigma', 'fiducial_grid_m', 'fiducial_position_sigma_m',
                     'fiducial_yaw_sigma_rad', 'gate_chi2', 'history_s', 'max_delay_s',
                     'relocalize_window_s', 'relocalize_position_m', 'relocalize_heading_rad'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'LocalizationConfig.{name} must be finite and > 0, got {value!r}')


@dataclass
class LocalizationStats:
    """Counters of what the filter did with its measurements."""

    epochs: int = 0
    gyro_updates: int = 0
    fiducials_accepted: int = 0
    fiducials_rejected: int = 0       # failed the gate
    fiducials_too_old: int = 0        # older than the history buffer
    relocalizations: int = 0          # pose reset from sightings that agreed with each other


@dataclass
class _Sighting:
    sighting: FiducialSighting
    shift: np.ndarray                 # (3,) pose change from the epoch to the frame time (map)


@dataclass
class _Epoch:
    t_s: float
    x: np.ndarray
    P: np.ndarray
    dn: np.ndarray                    # count increments that led here from the previous epoch
    dt_s: float
    gyro: tuple[float, float] | None  # (integrated gyro [rad], its variance) over the interval
    dphi_reg: np.ndarray              # wheel increments for the radius-scale Jacobian [rad]
    creep_var: np.ndarray             # variance of a still wheel's sub-count motion [rad^2]
    sightings: list[_Sighting] = field(default_factory=list)
    reset: Pose2D | None = None       # re-localized here: the pose is set to this after propagation


@dataclass(frozen=True)
class _Rejected:
    """A gated-out sighting: the pose it implies and the filter's pose, both at its frame time."""

    t_s: float
    code: tuple[int, int]
    implied: Pose2D
    estimate: Pose2D


def _arc(d: np.ndarray) -> tuple[float, float, float, float]:
    """a = sin(t)/t, b = (1 - cos t)/t and their derivatives for t = d[2]."""
    t = float(d[2])
    if abs(t) < 1e-4:
        return 1.0 - t * t / 6.0, t / 2.0 - t ** 3 / 24.0, -t / 3.0, 0.5 - t * t / 8.0
    s, c = math.sin(t), math.cos(t)
    return s / t, (1.0 - c) / t, (t * c - s) / (t * t), (t * s - (1.0 - c)) / (t * t)


class LocalizationFilter:
    """The EKF; feed it measurements in the order they become available with ``add``."""

    def __init__(self, pose: Pose2D, t_s: float, config: LocalizationConfig = LocalizationConfig(),
                 counts: tuple[float, float, float] | None = None,
                 radius_scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
                 radius_scale_sigma: float | tuple[float, float, float] | None = None,
                 gyro_bias_rad_s: float = 0.0, gyro_bias_sigma_rad_s: float | None = None):
        self.config = config
        self.grid = FiducialGrid(config.fiducial_grid_m)
        p = config.params
        self._q = 2.0 * math.pi / p.counts_per_rev
        self._r = p.wheel_radius_m
        L = p.wheel_base_m
        self._M = np.array([[2.0 / 3.0, -1.0 / 3.0, -1.0 / 3.0],
                            [0.0, 1.0 / _S3, -1.0 / _S3],
                            [1.0 / (3 * L), 1.0 / (3 * L), 1.0 / (3 * L)]])
        self._quant_var = self._q ** 2 / 12.0 if config.encoder_quantized else 0.0
        self._F_template = np.vstack((np.eye(N_STATE), np.eye(N_STATE)[ITH]))
        self._G_template = np.zeros((N_STATE + 1, 10))
        self._G_template[7:10, 0:3] = np.eye(3)
        self._G_template[IB, 6] = 1.0
        self._G_template[IK, 7:10] = np.eye(3)
        x = np.zeros(N_STATE)
        x[IX], x[IY], x[ITH] = pose.x, pose.y, pose.theta
        x[IB] = gyro_bias_rad_s
        x[IK] = radius_scale
        k_sigma = np.broadcast_to(np.asarray(config.radius_scale_sigma if radius_scale_sigma is None
                                             else radius_scale_sigma, dtype=float), (3,))
        b_sigma = config.gyro_bias_sigma_rad_s if gyro_bias_sigma_rad_s is None \
            else gyro_bias_sigma_rad_s
        P = np.diag([config.position_sigma_m ** 2, config.position_sigma_m ** 2,
                     config.heading_sigma_rad ** 2, b_sigma ** 2, *(k_sigma ** 2),
                     *([self._quant_var] * 3)])
        self._counts = None if counts is None else np.asarray(counts, dtype=float)
        self._epochs: list[_Epoch] = [_Epoch(t_s, x, P, np.zeros(3), 0.0, None, np.zeros(3),
                                             np.zeros(3))]
        self._valid_upto = 0          # epochs after this one wait for re-propagation
        # Time of each wheel's latest count change (a still wheel may creep less than a count).
        self._last_change_s = np.full(3, -math.inf)
        # Recent (t, counts) readings, for the regressor of the radius scales (see _regressor).
        self._readings: deque[tuple[float, np.ndarray]] = deque(maxlen=REGRESSOR_WINDOW + 2)
        if self._counts is not None:
            self._readings.append((t_s, self._counts))
        self._gyro: list[GyroSample] = []
        self._pending: list[FiducialSighting] = []
        self._rejected: deque[_Rejected] = deque(maxlen=16)
        # The latest re-localization: (code (col, row), how far [m] and by how much [rad] the pose
        # estimate at that sighting's time was moved).
        self.last_relocalization: tuple[tuple[int, int], float, float] | None = None
        self.stats = LocalizationStats()
        self._R_fid = np.diag([config.fiducial_position_sigma_m ** 2,
                               config.fiducial_position_sigma_m ** 2,
                               config.fiducial_yaw_sigma_rad ** 2])

    # Results ------------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Time of the latest epoch [s]."""
        return self._epochs[-1].t_s

    @property
    def state(self) -> np.ndarray:
        return self._latest().x.copy()

    @property
    def covariance(self) -> np.ndarray:
        return self._latest().P.copy()

    @property
    def pose(self) -> Pose2D:
        """The pose estimate at the latest epoch (map frame)."""
        x = self._latest().x
        return Pose2D(float(x[IX]), float(x[IY]), wrap_angle(float(x[ITH])))

    @property
    def pose_covariance(self) -> np.ndarray:
        """3x3 covariance of (x [m], y [m], theta [rad])."""
        return self._latest().P[:3, :3].copy()

    @property
    def gyro_bias_rad_s(self) -> float:
        return float(self._latest().x[IB])

    @property
    def gyro_bias_sigma_rad_s(self) -> float:
        return math.sqrt(self._latest().P[IB, IB])

    @property
    def radius_scale(self) -> np.ndarray:
        """Estimated true / nominal wheel radius, per wheel."""
        return self._latest().x[IK].copy()

    @property
    def radius_scale_sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self._latest().P)[IK])

    def pose_at(self, t_s: float) -> Pose2D | None:
        """The (smoothed by later fiducials) pose at the latest epoch at or before ``t_s``, if the
        history still holds it."""
        self._repropagate()
        for e in reversed(self._epochs):
            if e.t_s <= t_s + _EPS_S:
                return Pose2D(float(e.x[IX]), float(e.x[IY]), wrap_angle(float(e.x[ITH])))
        return None

    # Input --------------------------------------------------------------------------------------
    def add(self, m: Measurement) -> None:
        """Feed one measurement (in the order measurements become available)."""
        if isinstance(m, GyroSample):
            self.add_gyro(m)
        elif isinstance(m, EncoderSample):
            self.add_encoders(m)
        elif isinstance(m, FiducialSighting):
            self.add_fiducial(m)
        else:
            raise TypeError(f'unknown measurement type {type(m).__name__}')

    def add_gyro(self, sample: GyroSample) -> None:
        """Buffer a gyro sample; it is used by the encoder epoch whose interval it overlaps."""
        if not (math.isfinite(sample.rate_rad_s) and sample.period_s > 0):
            raise ValueError(f'gyro sample: need a finite rate and a period > 0, got {sample!r}')
        self._gyro.append(sample)

    def add_encoders(self, sample: EncoderSample) -> None:
        """A new encoder reading: propagate to its time (one epoch), then apply the gyro."""
        counts = np.asarray(sample.counts, dtype=float)
        if counts.shape != (3,) or not np.all(np.isfinite(counts)):
            raise ValueError(f'encoder sample: need 3 finite counts, got {sample.counts!r}')
        last = self._latest()
        if self._counts is None:
            self._counts = counts
            last.t_s = max(last.t_s, sample.t_s)
            self._readings.append((last.t_s, counts))
            return
        dt = sample.t_s - last.t_s
        if dt <= _EPS_S:
            return
        dn = counts - self._counts
        self._counts = counts
        gyro = self._integrate_gyro(last.t_s, sample.t_s)
        reg = self._regressor(dn, dt)
        self._readings.append((sample.t_s, counts))
        creep = self._creep_variance(dn, last.t_s, dt)
        self._last_change_s[dn != 0] = sample.t_s
        x, P = self._propagate(last.x, last.P, dn, dt, gyro, reg, creep)
        self._epochs.append(_Epoch(sample.t_s, x, P, dn, dt, gyro, reg, creep))
        self._valid_upto = len(self._epochs) - 1
        self.stats.epochs += 1
        horizon = sample.t_s - self.config.history_s
        while len(self._epochs) > 2 and self._epochs[1].t_s < horizon:
            self._epochs.pop(0)
            self._valid_upto -= 1
        if self._pending:
            ready = [f for f in self._pending if f.t_s <= sample.t_s + _EPS_S]
            self._pending = [f for f in self._pending if f.t_s > sample.t_s + _EPS_S]
            for f in ready:
                self._apply_delayed(f)

    def add_fiducial(self, sighting: FiducialSighting) -> None:
        """A sighting taken at ``sighting.t_s`` (maybe in the past): applied at that time."""
        if sighting.t_s > self._epochs[-1].t_s + _EPS_S:
            self._pending.append(sighting)
            return
        self._apply_delayed(sighting)

    # Internals ----------------------------------------------------------------------------------
    def _creep_variance(self, dn: np.ndarray, t0: float, dt: float) -> np.ndarray:
        """Variance [rad^2] of the motion of a wheel whose count did not change over (t0, t0 + dt]:
        no change for the time t_c since its last count means it turned slower than one count per
        t_c (while it slows down, e.g. after a stop command), so it moved at most about q dt / t_c;
        taken as uniform within +-that. The sum over a stop stays below about a count, and a
        wheel at rest for long adds (almost) nothing, which keeps the standstill bias estimate sharp.
        Without quantization an unchanged reading means an exactly still wheel."""
        if not self.config.encoder_quantized:
            return np.zeros(3)
        since = np.maximum(t0 + dt - self._last_change_s, dt)
        bound = self._q * dt / since
        return np.where(dn == 0, bound * bound / 3.0, 0.0)

    def _regressor(self, dn: np.ndarray, dt: float) -> np.ndarray:
        """Wheel increments [rad] at which the Jacobian of the rim displacements with respect to the
        radius scales is evaluated: the mean wheel speed over the window of readings that ends one
        reading before this interval, times dt. The interval's own counts would do for the mean, but
        they carry its quantization error, which also drives the gyro innovation: an
        errors-in-variables correlation that pulls the mean scale down when the robot translates
        (the rotation the counts show is then pure quantization noise)."""
        current = dn * self._q
        if len(self._readings) < 3:
            return current
        t_a, c_a = self._readings[0]
        t_b, c_b = self._readings[-2]
        if t_b - t_a <= _EPS_S:
            return current
        smooth = (c_b - c_a) * self._q * (dt / (t_b - t_a))
        # While a wheel speeds up, slows down or reverses, the window lags: use the interval's own
        # counts then (the correlation only matters in steady motion).
        changing = np.abs(current - smooth) > REGRESSOR_SWITCH_COUNTS * self._q
        return np.where(changing, current, smooth)

    def _integrate_gyro(self, t0: float, t1: float) -> tuple[float, float] | None:
        """(integral of the gyro over (t0, t1] [rad], variance) or None without samples."""
        cfg = self.config
        total, covered = 0.0, 0.0
        last_rate = None
        keep: list[GyroSample] = []
        for g in self._gyro:
            a, b = g.t_s - g.period_s, g.t_s
            overlap = min(b, t1) - max(a, t0)
            if overlap > 0:
                total += g.rate_rad_s * overlap
                covered += overlap
            last_rate = g.rate_rad_s
            if b > t1 + _EPS_S:
                keep.append(g)
        self._gyro = keep
        if last_rate is None or covered <= 0.5 * (t1 - t0):
            return None
        gap = max(0.0, (t1 - t0) - covered)
        total += last_rate * gap
        var = cfg.gyro_noise_density_rad_s_sqrt_hz ** 2 * covered \
            + (cfg.gyro_gap_rate_sigma_rad_s * gap) ** 2
        return total, var

    def _propagate(self, x0: np.ndarray, P0: np.ndarray, dn: np.ndarray, dt: float,
                   gyro: tuple[float, float] | None,
                   dphi_reg: np.ndarray, creep_var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        r, q, M = self._r, self._q, self._M
        k = x0[IK]
        moving = (dn != 0).astype(float)
        e_old = x0[IE]
        dphi = dn * q - e_old * moving                   # e_new has mean 0 for a moving wheel
        u = r * k * dphi
        d = M @ u
        a, b, da, db = _arc(d)
        lx, ly = a * d[0] - b * d[1], b * d[0] + a * d[1]
        th = x0[ITH]
        c, s = math.cos(th), math.sin(th)
        x1 = x0.copy()
        x1[IX] += c * lx - s * ly
        x1[IY] += s * lx + c * ly
        x1[ITH] = th + d[2]
        x1[IE] = e_old * (1.0 - moving)
        # Jacobians, built in the rows of the augmented system: the state (10) and, in row 10, a
        # clone of the start heading for the gyro update.
        dl_dd = np.array([[a, -b, da * d[0] - db * d[1]],
                          [b, a, db * d[0] + da * d[1]]])
        Jd = np.zeros((3, 3))
        Jd[0] = c * dl_dd[0] - s * dl_dd[1]
        Jd[1] = s * dl_dd[0] + c * dl_dd[1]
        Jd[2, 2] = 1.0
        JdM = Jd @ M
        Fy = self._F_template.copy()                     # identity on the state, clone row
        Fy[IX, ITH] = -(s * lx + c * ly)
        Fy[IY, ITH] = c * lx - s * ly
        Fy[:3, IK] = JdM * (r * dphi_reg)
        Fy[:3, IE] = JdM * (-r * k * moving)
        for i in range(3):
            if moving[i]:
                Fy[7 + i, :] = 0.0
        # Noise: e_new (3: a moving wheel's new quantization error, a still wheel's creep),
        # slip (3), bias walk (1), radius-scale walk (3).
        Gy = self._G_template.copy()
        Gy[:3, 0:3] = JdM * (r * k)
        Gy[:3, 3:6] = JdM
        w = np.empty(10)
        w[0:3] = self._quant_var * moving + creep_var * (1.0 - moving)
        w[3:6] = cfg.slip_variance_rate_s * u * u / dt
        w[6] = cfg.gyro_bias_random_walk_rad_s_sqrt_s ** 2 * dt
        w[7:10] = cfg.radius_scale_random_walk_per_sqrt_s ** 2 * dt
        if gyro is None:
            F, G = Fy[:N_STATE], Gy[:N_STATE]
            P1 = F @ P0 @ F.T + (G * w) @ G.T
            return x1, 0.5 * (P1 + P1.T)
        Py = Fy @ P0 @ Fy.T + (Gy * w) @ Gy.T
        # The gyro measures theta1 - theta0 + b dt (H = [theta: 1, b: dt, clone: -1]).
        z, var = gyro
        innovation = z - (d[2] + x1[IB] * dt)
        PH = Py[:, ITH] + dt * Py[:, IB] - Py[:, N_STATE]
        S = PH[ITH] + dt * PH[IB] - PH[N_STATE] + var
        K = PH / S
        self.stats.gyro_updates += 1
        P1 = Py[:N_STATE, :N_STATE] - np.outer(K[:N_STATE], PH[:N_STATE])
        return x1 + K[:N_STATE] * innovation, 0.5 * (P1 + P1.T)

    def _fiducial_update(self, x: np.ndarray, P: np.ndarray, f: FiducialSighting,
                         shift: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        code = self.grid.code_pose(f.col, f.row)
        cc, sc = math.cos(code.theta), math.sin(code.theta)
        Rt = np.array([[cc, sc], [-sc, cc]])            # map -> code frame
        px, py = x[IX] + shift[0] - code.x, x[IY] + shift[1] - code.y
        h = np.array([cc * px + sc * py, -sc * px + cc * py, x[ITH] + shift[2] - code.theta])
        z = np.array([f.x_m, f.y_m, f.theta_rad])
        nu = z - h
        nu[2] = wrap_angle(float(nu[2]))
        H = np.zeros((3, N_STATE))
        H[:2, :2] = Rt
        H[2, ITH] = 1.0
        PHt = P @ H.T
        S = H @ PHt + self._R_fid
        Sinv = np.linalg.inv(S)
        if float(nu @ Sinv @ nu) > self.config.gate_chi2:
            return x, P, False
        K = PHt @ Sinv
        x1 = x + K @ nu
        x1[ITH] = wrap_angle(float(x1[ITH]))
        A = np.eye(N_STATE) - K @ H
        P1 = A @ P @ A.T + K @ self._R_fid @ K.T
        return x1, 0.5 * (P1 + P1.T), True

    def _apply_delayed(self, f: FiducialSighting) -> None:
        epochs = self._epochs
        j = None
        for i in range(len(epochs) - 1, -1, -1):
            if epochs[i].t_s <= f.t_s + _EPS_S:
                j = i
                break
        if j is None or epochs[-1].t_s - f.t_s > self.config.max_delay_s:
            self.stats.fiducials_too_old += 1
            return
        self._repropagate(j + 1)
        shift = np.zeros(3)
        if j + 1 < len(epochs):
            e0, e1 = epochs[j], epochs[j + 1]
            alpha = (f.t_s - e0.t_s) / (e1.t_s - e0.t_s)
            diff = e1.x[:3] - e0.x[:3]
            diff[2] = wrap_angle(float(diff[2]))
            shift = alpha * diff
        e = epochs[j]
        x, P, ok = self._fiducial_update(e.x, e.P, f, shift)
        if not ok:
            self.stats.fiducials_rejected += 1
            self._on_rejected(j, f, shift)
            return
        self._rejected.clear()
        self.stats.fiducials_accepted += 1
        e.x, e.P = x, P
        e.sightings.append(_Sighting(f, shift))
        # The later epochs are propagated again when next needed (one pass for a burst of late
        # sightings, not one per sighting).
        self._valid_upto = min(self._valid_upto, j)

    def _on_rejected(self, j: int, f: FiducialSighting, shift: np.ndarray) -> None:
        """Keep a gated-out sighting; re-localize at epoch ``j`` if an earlier one of another code
        agrees with it on the motion between them (a lone wrong code cannot confirm itself)."""
        cfg = self.config
        x = self._epochs[j].x
        estimate = Pose2D(float(x[IX] + shift[0]), float(x[IY] + shift[1]),
                          wrap_angle(float(x[ITH] + shift[2])))
        implied = self.grid.code_pose(f.col, f.row).compose(Pose2D(f.x_m, f.y_m, f.theta_rad))
        new = _Rejected(f.t_s, (f.col, f.row), implied, estimate)
        for old in reversed(self._rejected):
            if old.code == new.code or new.t_s - old.t_s > cfg.relocalize_window_s:
                continue
            seen = new.implied.relative_to(old.implied)          # the motion the codes saw
            moved = new.estimate.relative_to(old.estimate)       # the motion the filter saw
            distance = math.hypot(moved.x, moved.y)
            if (math.hypot(seen.x - moved.x, seen.y - moved.y)
                    <= cfg.relocalize_position_m + cfg.relocalize_position_per_m * distance
                    and abs(wrap_angle(seen.theta - moved.theta)) <= cfg.relocalize_heading_rad):
                back = Pose2D(implied.x - float(shift[0]), implied.y - float(shift[1]),
                              wrap_angle(implied.theta - float(shift[2])))
                self._epochs[j].reset = back
                self._epochs[j].x, self._epochs[j].P = self._reset(x, self._epochs[j].P, back)
                self._valid_upto = min(self._valid_upto, j)
                self.stats.relocalizations += 1
                self.last_relocalization = (new.code, estimate.distance_to(implied),
                                            abs(wrap_angle(implied.theta - estimate.theta)))
                self._rejected.clear()
                return
        self._rejected.append(new)

    def _reset(self, x: np.ndarray, P: np.ndarray, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
        """The state with its pose set to ``pose``: uncorrelated with the rest, with a sigma of
        twice a sighting's (bias, radius scales and their covariance are kept)."""
        x1 = x.copy()
        x1[IX], x1[IY], x1[ITH] = pose.x, pose.y, pose.theta
        P1 = P.copy()
        P1[:3, :] = 0.0
        P1[:, :3] = 0.0
        P1[:3, :3] = 4.0 * self._R_fid
        return x1, P1

    def _repropagate(self, upto: int | None = None) -> None:
        """Bring epochs (valid_upto, upto] up to date from their stored inputs and sightings."""
        epochs = self._epochs
        upto = len(epochs) - 1 if upto is None else min(upto, len(epochs) - 1)
        for i in range(self._valid_upto + 1, upto + 1):
            prev, cur = epochs[i - 1], epochs[i]
            x, P = self._propagate(prev.x, prev.P, cur.dn, cur.dt_s, cur.gyro, cur.dphi_reg,
                                   cur.creep_var)
            if cur.reset is not None:
                x, P = self._reset(x, P, cur.reset)
            for sg in cur.sightings:
                x, P, _ = self._fiducial_update(x, P, sg.sighting, sg.shift)
            cur.x, cur.P = x, P
        self._valid_upto = max(self._valid_upto, upto)

    def _latest(self) -> _Epoch:
        self._repropagate()
        return self._epochs[-1]


def config_for_profile(profile, params: RobotParams = DEFAULT_ROBOT) -> LocalizationConfig:
    """A filter configuration whose noise model matches a simulator noise profile (the figures a
    datasheet and the hardware survey give; the robot's own radius errors and bias stay unknown).
    The plant draws slip per 1 ms sub-step. Small floors keep the filter well conditioned with the
    noise-free ``ideal`` profile."""
    base = LocalizationConfig(params=params)
    return replace(
        base,
        slip_variance_rate_s=max(profile.slip_sigma, 1e-3) ** 2 * 0.001,
        encoder_quantized=bool(profile.encoder_quantization),
        gyro_noise_density_rad_s_sqrt_hz=max(profile.gyro_noise_density_rad_s_sqrt_hz, 1e-6),
        gyro_bias_random_walk_rad_s_sqrt_s=max(profile.gyro_bias_random_walk_rad_s_sqrt_s, 1e-7),
        gyro_bias_sigma_rad_s=max(profile.gyro_turn_on_bias_rad_s, 1e-4),
        radius_scale_sigma=max(profile.wheel_radius_error, 1e-4),
        fiducial_grid_m=profile.fiducial_grid_m,
        fiducial_position_sigma_m=max(profile.fiducial_position_sigma_m, 1e-4),
        fiducial_yaw_sigma_rad=max(profile.fiducial_yaw_sigma_rad, 1e-4))
