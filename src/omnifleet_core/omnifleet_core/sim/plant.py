"""The plant simulator: true robot motion from commanded wheel speeds (or PWM duties), at 1 kHz.

Per wheel i, each step of dt (1 ms):
  * duty d = clip(w_cmd / w_no_load, -1, 1); a PWM dead zone z gives a steady-state speed
    w_ss = g_i * w_no_load * sign(d) * max(0, |d| - z) / (1 - z), with g_i the motor's fixed gain error;
  * the motor follows w_ss as a first-order lag with time constant tau (exact discretisation);
  * the wheel turns by w dt (what the encoder measures: cumulative counts, quantized to whole counts in
    the realistic profile) and its rim moves the ground by r_i w dt (1 + n), r_i the wheel's true
    radius, n ~ N(0, slip_sigma) the slip;
  * the three ground displacements give the body displacement (forward kinematics) and the true pose
    advances along the exact arc.
The true pose is ground truth (map frame): only tests and evaluation may read it; a robot's software
sees only the encoder counts. ``FleetPlant`` steps many robots at once with numpy.

Latched pairs (docking): ``couple(a, b)`` freezes robot b's pose relative to robot a. The pair then
moves as one rigid body: each sub-step, the six wheels' ground displacements are fitted in the least-
squares sense by one rigid displacement of the pair (the wheels that disagree slip), robot a moves by
it and robot b follows at its frozen offset. ``fight_rad_s(a)`` reports how much the members' commanded
wheel speeds disagree with the rigid constraint: the RMS over the six wheels of the part of the
speeds the commands ask of the motors (through the nominal PWM dead zone, so that a dead-zone
pre-compensation is not counted as a fight) that no rigid motion of the pair can produce [rad/s]
(0 when the commands agree).
``nudge`` moves a robot without turning its wheels (the simulated bump of a missed latch); ``place``
puts one (and its latched partner) at a pose and ``halt`` stalls its motors (a contact,
sim/contacts.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import wheel_matrix
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_core.sim.noise import NoiseProfile, load_noise_profile

_S = math.sqrt(3.0) / 2.0


@dataclass(frozen=True)
class SubstepTrajectory:
    """The true state at the end of every sub-step of one ``FleetPlant.step`` call (ground truth,
    for the simulated sensors). ``k`` sub-steps, ``n`` robots; all arrays are fresh copies."""

    t_start_s: float             # plant time before the call [s]
    t_s: np.ndarray              # (k,) time at each sub-step's end [s]
    x_m: np.ndarray              # (k, n) map frame [m]
    y_m: np.ndarray              # (k, n)
    yaw_unwrapped_rad: np.ndarray  # (k, n) heading, not wrapped (continuous through +-pi) [rad]
    wheel_angle_rad: np.ndarray  # (k, n, 3) cumulative wheel angles (what the encoders measure)
    start_x_m: np.ndarray        # (n,) state before the call
    start_y_m: np.ndarray
    start_yaw_unwrapped_rad: np.ndarray
    start_wheel_angle_rad: np.ndarray  # (n, 3)


@dataclass
class Coupling:
    """A latched pair: robot ``b`` rigidly at ``offset`` (its pose in robot ``a``'s body frame)."""

    a: int
    b: int
    offset: Pose2D
    yaw_offset_unwrapped_rad: float
    rigid: np.ndarray          # (6, 3): rim displacements of a's then b's wheels per a-frame displacement
    fit: np.ndarray            # (3, 6): least-squares inverse of ``rigid``
    projector: np.ndarray      # (6, 6): I - rigid @ fit (the part no rigid motion produces)
    fight_rad_s: float = 0.0   # last step's disagreement of the commanded wheel speeds
    fight_max_rad_s: float = 0.0
    fight_sum_sq: float = 0.0
    fight_samples: int = 0


def rigid_pair_matrix(offset: Pose2D, wheel_base_m: float) -> np.ndarray:
    """(6, 3) matrix: the six rim displacements [m] (robot a's three wheels, then robot b's) caused by
    a small rigid displacement (dx, dy [m], dtheta [rad]) of robot a's body frame, robot b being at
    ``offset`` in that frame."""
    m = wheel_matrix(wheel_base_m)
    c, s = math.cos(offset.theta), math.sin(offset.theta)
    rot = np.array([[c, s], [-s, c]])                     # a-frame vectors into b's frame
    lever = np.array([[1.0, 0.0, -offset.y], [0.0, 1.0, offset.x]])
    t = np.zeros((3, 3))
    t[:2] = rot @ lever
    t[2, 2] = 1.0
    return np.vstack([m, m @ t])


class FleetPlant:
    """N simulated robots of one noise profile, stepped together. Arrays are indexed by robot."""

    def __init__(self, initial_poses: Sequence[Pose2D], profile: NoiseProfile | str = 'ideal',
                 seed: int = 0, params: RobotParams = DEFAULT_ROBOT, dt_s: float = 0.001):
        if isinstance(profile, str):
            profile = load_noise_profile(profile)
        if dt_s <= 0:
            raise ValueError(f'dt_s must be > 0, got {dt_s}')
        self.profile = profile
        self.params = params
        self.dt_s = dt_s
        self.seed = seed
        n = len(initial_poses)
        self.n = n
        self.time_s = 0.0
        self.x = np.array([p.x for p in initial_poses], dtype=float)
        self.y = np.array([p.y for p in initial_poses], dtype=float)
        self.theta = np.array([p.theta for p in initial_poses], dtype=float)
        self.rng = np.random.default_rng(seed)
        # Fixed per-robot errors, drawn first and in a fixed order so a seed means one robot.
        self.motor_gain = 1.0 + self.rng.uniform(-1, 1, (n, 3)) * profile.motor_gain_error
        self.wheel_radius_m = params.wheel_radius_m * (
            1.0 + self.rng.uniform(-1, 1, (n, 3)) * profile.wheel_radius_error)
        self.commanded = np.zeros((n, 3))        # rad/s, what the motor driver was told
        self.wheel_speed = np.zeros((n, 3))      # rad/s, actual
        self.wheel_angle = np.zeros((n, 3))      # rad, cumulative
        # Multiplies the actual motor speed: 0.5 makes a robot run at half speed (fleet tests).
        self.speed_scale = np.ones(n)
        self._count_scale = params.counts_per_rev / (2.0 * math.pi)
        # Heading integrated without wrapping [rad] (ground truth; the simulated gyro reads it).
        self.yaw_unwrapped_rad = self.theta.copy()
        # Called after every step() with its SubstepTrajectory (simulated sensors); the per-sub-step
        # arrays are only built when someone listens.
        self.substep_listeners: list[Callable[[SubstepTrajectory], None]] = []
        self.couplings: list[Coupling] = []

    # Latched pairs ------------------------------------------------------------------------------
    def couple(self, a: int, b: int) -> Coupling:
        """Latch robot ``b`` to robot ``a`` at their current relative pose (frozen from now on)."""
        for i in (a, b):
            if not 0 <= i < self.n:
                raise ValueError(f'couple: robot index {i} out of range (0..{self.n - 1})')
            if self.coupling_of(i) is not None:
                raise ValueError(f'couple: robot {i} is already latched to another')
        if a == b:
            raise ValueError('couple: a robot cannot latch to itself')
        offset = self.true_pose(b).relative_to(self.true_pose(a))
        rigid = rigid_pair_matrix(offset, self.params.wheel_base_m)
        fit = np.linalg.pinv(rigid)
        coupling = Coupling(a, b, offset,
                            float(self.yaw_unwrapped_rad[b] - self.yaw_unwrapped_rad[a]), rigid, fit,
                            np.eye(6) - rigid @ fit)
        self.couplings.append(coupling)
        return coupling

    def uncouple(self, index: int) -> None:
        """Release the pair that robot ``index`` belongs to (nothing if it is not latched)."""
        self.couplings = [c for c in self.couplings if index not in (c.a, c.b)]

    def coupling_of(self, index: int) -> Coupling | None:
        """The latched pair robot ``index`` belongs to, or None."""
        for c in self.couplings:
            if index in (c.a, c.b):
                return c
        return None

    def fight_rad_s(self, index: int) -> float:
        """Last step's RMS disagreement [rad/s] of the pair's commanded wheel speeds with the rigid
        constraint (0 when robot ``index`` is not latched)."""
        c = self.coupling_of(index)
        return 0.0 if c is None else c.fight_rad_s

    def nudge(self, index: int, dx_m: float, dy_m: float) -> None:
        """Move robot ``index`` by (dx, dy) [m] in the map frame without turning its wheels (a bump:
        the encoders do not see it)."""
        if self.coupling_of(index) is not None:
            raise ValueError(f'nudge: robot {index} is latched; release it first')
        self.x[index] += dx_m
        self.y[index] += dy_m

    def place(self, index: int, pose: Pose2D) -> None:
        """Put robot ``index`` at ``pose`` (map frame) without turning its wheels (a contact cut the
        step short); its latched partner, if any, moves with it at its frozen offset."""
        cp = self.coupling_of(index)
        if cp is not None and index == cp.b:
            # robot_a from robot_b: pose_a = pose_b composed with the inverse of the offset.
            inverse = Pose2D().relative_to(cp.offset)
            self.place(cp.a, pose.compose(inverse))
            return
        dtheta = (pose.theta - self.theta[index] + math.pi) % (2.0 * math.pi) - math.pi
        self.x[index], self.y[index] = pose.x, pose.y
        self.theta[index] = (pose.theta + math.pi) % (2.0 * math.pi) - math.pi
        self.yaw_unwrapped_rad[index] += dtheta
        if cp is not None:
            bx, by, byaw = self._follower(cp, self.x[cp.a], self.y[cp.a], self.yaw_unwrapped_rad[cp.a])
            dtheta_b = byaw - self.yaw_unwrapped_rad[cp.b]
            self.x[cp.b], self.y[cp.b], self.yaw_unwrapped_rad[cp.b] = bx, by, byaw
            self.theta[cp.b] = (self.theta[cp.b] + dtheta_b + math.pi) % (2.0 * math.pi) - math.pi

    def halt(self, index: int) -> None:
        """Stall robot ``index``'s motors (and its latched partner's): commanded and actual wheel
        speeds zero at once (it hit something)."""
        cp = self.coupling_of(index)
        for i in ((cp.a, cp.b) if cp is not None else (index,)):
            self.commanded[i] = 0.0
            self.wheel_speed[i] = 0.0

    # Inputs -------------------------------------------------------------------------------------
    def command(self, index: int, wheel_speeds_rad_s: Sequence[float]) -> None:
        """Set robot ``index``'s commanded wheel speeds [rad/s] (held until the next command)."""
        w = np.asarray(wheel_speeds_rad_s, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise ValueError(f'wheel speeds must be 3 finite numbers, got {wheel_speeds_rad_s!r}')
        self.commanded[index] = w

    def stop(self, index: int) -> None:
        """Command zero speed on all three wheels of robot ``index``."""
        self.commanded[index] = 0.0

    def drive(self, index: int, duties: Sequence[float]) -> None:
        """Set robot ``index``'s PWM duties in [-1, 1] (what a motor controller puts on the driver),
        held until the next call. The motor model is duty-driven: this is ``command`` with the speeds
        duty x no-load speed."""
        d = np.asarray(duties, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(np.abs(d) > 1.0):
            raise ValueError(f'duties must be 3 finite numbers in [-1, 1], got {duties!r}')
        self.commanded[index] = d * self.params.no_load_speed_rad_s

    # Dynamics -----------------------------------------------------------------------------------
    def _steady_state(self) -> np.ndarray:
        p = self.profile
        w0 = self.params.no_load_speed_rad_s
        duty = np.clip(self.commanded / w0, -1.0, 1.0)
        mag = np.maximum(0.0, np.abs(duty) - p.pwm_dead_zone) / (1.0 - p.pwm_dead_zone)
        return np.sign(duty) * mag * w0 * self.motor_gain * self.speed_scale[:, None]

    def _driven_speeds(self) -> np.ndarray:
        """(n, 3) the speeds [rad/s] the commands ask of nominal motors (through the PWM dead zone,
        without the motors' unknown gain errors): what the fight is measured on."""
        p = self.profile
        w0 = self.params.no_load_speed_rad_s
        duty = np.clip(self.commanded / w0, -1.0, 1.0)
        mag = np.maximum(0.0, np.abs(duty) - p.pwm_dead_zone) / (1.0 - p.pwm_dead_zone)
        return np.sign(duty) * mag * w0

    def step(self, duration_s: float) -> None:
        """Advance every robot by ``duration_s`` [s] in steps of dt (the last step may be shorter).

        The commands are constant over the call, so the motor lag has a closed form and all the
        1 kHz sub-steps are computed at once (vectorised over time); the result is the same as
        stepping one dt at a time.
        """
        if duration_s <= 0:
            return
        steps = int(math.floor(duration_s / self.dt_s + 1e-9))
        rest = duration_s - steps * self.dt_s
        dts = np.full(steps + (1 if rest > 1e-12 else 0), self.dt_s)
        if rest > 1e-12:
            dts[-1] = rest
        if dts.size == 0:
            return
        p = self.profile
        target = self._steady_state()                           # (n, 3)
        elapsed = np.cumsum(dts)                                # (k,)
        if p.motor_time_constant_s > 0:
            # w(t) = target + (w0 - target) exp(-t / tau); each sub-step uses the speed at its end,
            # as the one-step update w += (target - w)(1 - exp(-dt / tau)) does.
            decay = np.exp(-elapsed / p.motor_time_constant_s)[:, None, None]
            speeds = target[None] + (self.wheel_speed - target)[None] * decay
        else:
            speeds = np.broadcast_to(target[None], (dts.size,) + target.shape)
        dphi = speeds * dts[:, None, None]                      # (k, n, 3)
        self.wheel_speed = speeds[-1].copy()
        listening = bool(self.substep_listeners)
        if listening:
            start = (self.time_s, self.x.copy(), self.y.copy(), self.yaw_unwrapped_rad.copy(),
                     self.wheel_angle.copy())
            wheel_angles = self.wheel_angle[None] + np.cumsum(dphi, axis=0)
        self.wheel_angle += dphi.sum(axis=0)
        ground = dphi * self.wheel_radius_m[None]
        if p.slip_sigma > 0:
            ground = ground * (1.0 + self.rng.normal(0.0, p.slip_sigma, ground.shape))
        u1, u2, u3 = ground[..., 0], ground[..., 1], ground[..., 2]   # (k, n)
        dx = (2.0 * u1 - u2 - u3) / 3.0
        dy = (u2 - u3) / (2.0 * _S)
        dth = (u1 + u2 + u3) / (3.0 * self.params.wheel_base_m)
        if self.couplings:
            driven = self._driven_speeds()
        for cp in self.couplings:
            # One rigid displacement of robot a's frame fits all six wheels (least squares).
            six = np.concatenate([ground[:, cp.a, :], ground[:, cp.b, :]], axis=1)    # (k, 6)
            fitted = six @ cp.fit.T
            dx[:, cp.a], dy[:, cp.a], dth[:, cp.a] = fitted[:, 0], fitted[:, 1], fitted[:, 2]
            cmd = np.concatenate([driven[cp.a], driven[cp.b]])
            cp.fight_rad_s = float(np.sqrt(np.mean((cp.projector @ cmd) ** 2)))
            cp.fight_max_rad_s = max(cp.fight_max_rad_s, cp.fight_rad_s)
            cp.fight_sum_sq += cp.fight_rad_s ** 2
            cp.fight_samples += 1
        small = np.abs(dth) < 1e-9
        safe = np.where(small, 1.0, dth)
        a = np.where(small, 1.0 - dth * dth / 6.0, np.sin(safe) / safe)
        b = np.where(small, dth / 2.0, (1.0 - np.cos(safe)) / safe)
        lx = a * dx - b * dy
        ly = b * dx + a * dy
        heading = self.theta[None] + np.cumsum(dth, axis=0) - dth   # heading at each sub-step's start
        c, s = np.cos(heading), np.sin(heading)
        gx, gy = c * lx - s * ly, s * lx + c * ly               # (k, n) map-frame displacements
        if listening:
            t0, x0, y0, yaw0, phi0 = start
            xs, ys = x0[None] + np.cumsum(gx, axis=0), y0[None] + np.cumsum(gy, axis=0)
            yaws = yaw0[None] + np.cumsum(dth, axis=0)
            for cp in self.couplings:
                xs[:, cp.b], ys[:, cp.b], yaws[:, cp.b] = self._follower(cp, xs[:, cp.a],
                                                                         ys[:, cp.a], yaws[:, cp.a])
            trajectory = SubstepTrajectory(
                t_start_s=t0, t_s=t0 + elapsed, x_m=xs, y_m=ys, yaw_unwrapped_rad=yaws,
                wheel_angle_rad=wheel_angles,
                start_x_m=x0, start_y_m=y0, start_yaw_unwrapped_rad=yaw0, start_wheel_angle_rad=phi0)
        self.x += gx.sum(axis=0)
        self.y += gy.sum(axis=0)
        total_dth = dth.sum(axis=0)
        self.yaw_unwrapped_rad = self.yaw_unwrapped_rad + total_dth
        for cp in self.couplings:
            bx, by, byaw = self._follower(cp, self.x[cp.a], self.y[cp.a], self.yaw_unwrapped_rad[cp.a])
            self.x[cp.b], self.y[cp.b], self.yaw_unwrapped_rad[cp.b] = bx, by, byaw
            total_dth[cp.b] = byaw - self.theta[cp.b]       # so that theta[b] becomes byaw, wrapped
        self.theta = (self.theta + total_dth + math.pi) % (2.0 * math.pi) - math.pi
        self.time_s += float(elapsed[-1])
        if listening:
            for listener in list(self.substep_listeners):
                listener(trajectory)

    @staticmethod
    def _follower(cp: Coupling, xa, ya, yaw_a):
        """Robot b's position and unwrapped heading from robot a's (arrays or floats)."""
        c, s = np.cos(yaw_a), np.sin(yaw_a)
        return (xa + c * cp.offset.x - s * cp.offset.y, ya + s * cp.offset.x + c * cp.offset.y,
                yaw_a + cp.yaw_offset_unwrapped_rad)

    # Outputs ------------------------------------------------------------------------------------
    def encoder_counts(self, index: int) -> np.ndarray:
        """Cumulative encoder counts of robot ``index`` (what the STM32 reports).

        Whole counts (int64) when the profile quantizes, exact fractional counts otherwise.
        """
        counts = self.wheel_angle[index] * self._count_scale
        if self.profile.encoder_quantization:
            return np.floor(counts).astype(np.int64)
        return counts.copy()

    def true_pose(self, index: int) -> Pose2D:
        """Ground-truth pose of robot ``index`` in the map frame. Tests and evaluation only."""
        return Pose2D(float(self.x[index]), float(self.y[index]), float(self.theta[index]))


class Plant:
    """One simulated robot: a ``FleetPlant`` of one."""

    def __init__(self, initial_pose: Pose2D = Pose2D(), profile: NoiseProfile | str = 'ideal',
                 seed: int = 0, params: RobotParams = DEFAULT_ROBOT, dt_s: float = 0.001):
        self.fleet = FleetPlant([initial_pose], profile, seed, params, dt_s)
        self.params = params
        self.profile = self.fleet.profile

    @property
    def time_s(self) -> float:
        return self.fleet.time_s

    @property
    def wheel_speeds(self) -> np.ndarray:
        """Actual wheel angular speeds [rad/s]."""
        return self.fleet.wheel_speed[0].copy()

    @property
    def wheel_radii_m(self) -> np.ndarray:
        """The wheels' true radii [m] (ground truth, for evaluation)."""
        return self.fleet.wheel_radius_m[0].copy()

    def command(self, wheel_speeds_rad_s: Sequence[float]) -> None:
        self.fleet.command(0, wheel_speeds_rad_s)

    def stop(self) -> None:
        self.fleet.stop(0)

    def drive(self, duties: Sequence[float]) -> None:
        self.fleet.drive(0, duties)

    def _driven_speeds(self) -> np.ndarray:
        """(n, 3) the speeds [rad/s] the commands ask of nominal motors (through the PWM dead zone,
        without the motors' unknown gain errors): what the fight is measured on."""
        p = self.profile
        w0 = self.params.no_load_speed_rad_s
        duty = np.clip(self.commanded / w0, -1.0, 1.0)
        mag = np.maximum(0.0, np.abs(duty) - p.pwm_dead_zone) / (1.0 - p.pwm_dead_zone)
        return np.sign(duty) * mag * w0

    def step(self, duration_s: float) -> None:
        self.fleet.step(duration_s)

    def encoder_counts(self) -> np.ndarray:
        return self.fleet.encoder_counts(0)

    def true_pose(self) -> Pose2D:
        return self.fleet.true_pose(0)
