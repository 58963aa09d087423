"""The offline tracking run: one simulated robot follows waypoints with a controller, no ROS.

Loop (the same as the navigate_waypoints server over the mock bridge, minus the transport):
  * the plant (sim/plant.py) integrates at 1 kHz between control ticks;
  * every control period (50 ms) the pose source turns what the robot can sense into a pose estimate
    (``OdometryPoseSource``: wheel odometry from the encoder counts), the controller gets that pose
    with the measured dt and returns a body twist, inverse kinematics (eq. 5.2) turns it into wheel
    speeds, saturated at the wheel limit, and the plant holds them until the next tick;
  * every tick records ground truth, wheel odometry, the controller's pose estimate, its target index
    and the wheel speeds measured from the encoder counts.

The pose source is the seam for localization: any object with ``reset(plant, pose)`` and
``update(plant, dt_s) -> Pose2D`` can replace odometry (e.g. ``estimation.sim_source.FusedPoseSource``);
its ``reset`` may let time pass (a standstill), and sample times count from the end of it. The
``odom`` samples and ``odom_*`` figures of the JSON record are those of the pose the controller
followed (the encoder odometry by default, the fused estimate with ``--localization fused``); the
encoder-only odometry is kept in every sample's ``odom`` field too.

Metrics (``TrackingMetrics``): the cross-track error of a sample is the distance from the pose to the
segment between the previous and the current target (the controller's target index at that sample);
maximum and RMSE (root of the mean of the squares over all control samples) against ground truth and
against the followed estimate; the final position and heading errors are ground truth against the last waypoint.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np

from omnifleet_core.control.base import (WaypointController, goal_time_limit_s, make_controller,
                                         signed_cross_track)
from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.kinematics import inverse_kinematics, saturate_wheel_speeds
from omnifleet_core.odometry import WheelOdometry
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_core.sim.noise import NoiseProfile, load_noise_profile
from omnifleet_core.sim.plant import Plant


class PoseSource(Protocol):
    """What the controller is told the robot's pose is (odom frame)."""

    name: str

    def reset(self, plant: Plant, pose: Pose2D) -> None:
        """Start at ``pose`` (the robot's known start pose), before the first tick."""

    def update(self, plant: Plant, dt_s: float) -> Pose2D:
        """The pose estimate now, ``dt_s`` [s] after the previous call. Reads only what a robot can
        sense from ``plant`` (encoder counts; never ``true_pose``)."""


class OdometryPoseSource:
    """Wheel odometry from the plant's encoder counts (what the paper's robot used)."""

    name = 'odom'

    def __init__(self, params: RobotParams = DEFAULT_ROBOT):
        self.params = params
        self.odometry = WheelOdometry(params)

    def reset(self, plant: Plant, pose: Pose2D) -> None:
        self.odometry.reset(pose, plant.encoder_counts())

    def update(self, plant: Plant, dt_s: float) -> Pose2D:
        return self.odometry.update(plant.encoder_counts(), dt_s)


def drive_compensation_options(profile: NoiseProfile | str) -> dict:
    """The tracker's drive-model options from a noise profile's nominal values: motor lag and PWM
    dead zone (the per-robot gain and radius errors are unknown to the controller)."""
    if isinstance(profile, str):
        profile = load_noise_profile(profile)
    return {'motor_time_constant_s': profile.motor_time_constant_s,
            'pwm_dead_zone': profile.pwm_dead_zone}


def closed_loop_drive_options(params: RobotParams = DEFAULT_ROBOT) -> dict:
    """The tracker's drive-model options for a robot whose MCU closes the wheel-speed loop (the
    firmware's PID: the hardware, and ``--sim-serial``): the robot's identified closed-loop lag and
    dead zone, in the keys of ``drive_compensation_options``."""
    return {'motor_time_constant_s': params.drive_lag_s, 'pwm_dead_zone': params.drive_dead_zone}


def controller_options_for(controller: str, profile: NoiseProfile | str) -> dict:
    """Options that tell controller ``controller`` the drive's nominal model: the tracker takes the
    profile's motor lag and dead zone (it identifies the actual ones on line), the seed nothing.
    For ``make_controller(name, params, **controller_options_for(name, profile))``."""
    return drive_compensation_options(profile) if controller == 'tracker' else {}


@dataclass
class TrackingSample:
    """One control tick."""

    t_s: float
    truth: Pose2D
    odom: Pose2D
    estimate: Pose2D
    target_index: int
    wheel_speeds_rad_s: tuple[float, float, float]      # measured from the encoder counts
    commanded_rad_s: tuple[float, float, float]         # sent to the motors this tick


@dataclass(frozen=True)
class TrackingMetrics:
    max_deviation_m: float
    rmse_m: float
    odom_max_deviation_m: float
    odom_rmse_m: float
    final_position_error_m: float
    final_heading_error_rad: float


@dataclass
class TrackingRun:
    """A finished run: inputs, samples and figures."""

    path: str
    controller: str
    noise: str
    seed: int
    waypoints: list[Pose2D]          # the start pose first, then the targets
    reached: bool
    duration_s: float
    samples: list[TrackingSample] = field(default_factory=list)
    metrics: TrackingMetrics | None = None

    def to_json_dict(self) -> dict:
        """The fields of ``omnifleet track --json`` (and only those)."""
        m = self.metrics
        return {
            'path': self.path, 'controller': self.controller, 'noise': self.noise,
            'seed': self.seed, 'reached': self.reached, 'duration_s': self.duration_s,
            'max_deviation_m': m.max_deviation_m, 'rmse_m': m.rmse_m,
            'odom_max_deviation_m': m.odom_max_deviation_m, 'odom_rmse_m': m.odom_rmse_m,
            'final_position_error_m': m.final_position_error_m,
            'final_heading_error_rad': m.final_heading_error_rad,
            'waypoints': [[p.x, p.y, p.theta] for p in self.waypoints],
            'truth': [[s.t_s, s.truth.x, s.truth.y, s.truth.theta] for s in self.samples],
            'odom': [[s.t_s, s.estimate.x, s.estimate.y, s.estimate.theta] for s in self.samples],
            'wheel_speeds': [[s.t_s, *s.wheel_speeds_rad_s] for s in self.samples],
        }


def cross_track_errors(poses: Sequence[Pose2D], target_indices: Sequence[int],
                       waypoints: Sequence[Pose2D]) -> np.ndarray:
    """|cross-track error| [m] of each pose against the segment (previous target, current target);
    ``waypoints`` starts with the start pose, target index i is ``waypoints[i + 1]``."""
    out = np.empty(len(poses))
    for k, (pose, i) in enumerate(zip(poses, target_indices)):
        i = min(max(i, 0), len(waypoints) - 2)
        out[k] = abs(signed_cross_track(pose, waypoints[i], waypoints[i + 1]))
    return out


def distances_from_path(track: Sequence[Pose2D], vertices: Sequence[Pose2D]) -> np.ndarray:
    """Each pose's distance [m] to its nearest segment of the polyline through ``vertices`` (for
    tracks with no target indices, e.g. recorded ground truth)."""
    if len(vertices) < 2 or not track:
        raise ValueError('distances_from_path: need two vertices and a non-empty track')
    a = np.array([[v.x, v.y] for v in vertices[:-1]])
    d = np.array([[v.x, v.y] for v in vertices[1:]]) - a
    length2 = np.maximum(np.sum(d * d, axis=1), 1e-18)
    p = np.array([[q.x, q.y] for q in track])[:, None, :]
    u = np.clip(np.sum((p - a) * d, axis=2) / length2, 0.0, 1.0)
    gap = p - (a + u[:, :, None] * d)
    return np.sqrt(np.sum(gap * gap, axis=2)).min(axis=1)


def farthest_from_path(track: Sequence[Pose2D], vertices: Sequence[Pose2D]) -> float:
    """The farthest any pose of ``track`` came from the polyline through ``vertices`` [m]."""
    return float(distances_from_path(track, vertices).max())


@dataclass(frozen=True)
class TruthFigures:
    """A recorded true track judged against the path it was sent (``truth_figures``)."""

    max_deviation_m: float          # farthest from the path, whole track
    rmse_m: float                   # RMS distance to the path while moving
    final_position_error_m: float   # last pose to the path's last vertex
    final_heading_error_rad: float
    moving_s: float                 # left the start -> reached its final rest (stamps)


def truth_figures(track: Sequence[Pose2D], stamps_s: Sequence[float], vertices: Sequence[Pose2D],
                  moved_m: float = 0.005) -> TruthFigures:
    """Judge a true track (e.g. recorded ``ground_truth`` with its stamps) against the polyline
    ``vertices`` (start first, goal last): distances to the nearest segment. The moving part runs from
    the last pose at rest at the start (within ``moved_m`` of the track's first pose) to the first pose
    at rest at the end (within ``moved_m`` of its last pose, never to leave again): the robot's time at
    rest before and after is counted neither in the RMSE nor in the time."""
    if len(track) != len(stamps_s):
        raise ValueError(f'stamps_s: {len(stamps_s)} stamps for {len(track)} poses')
    dist = distances_from_path(track, vertices)
    away_start = [k for k, p in enumerate(track) if p.distance_to(track[0]) > moved_m]
    away_end = [k for k, p in enumerate(track) if p.distance_to(track[-1]) > moved_m]
    if not away_start or not away_end:
        raise ValueError(f'track: the robot never moved more than {moved_m} m')
    first, last = max(away_start[0] - 1, 0), min(away_end[-1] + 1, len(track) - 1)
    moving = dist[first:last + 1]
    end, goal = track[-1], vertices[-1]
    return TruthFigures(
        max_deviation_m=float(dist.max()), rmse_m=float(np.sqrt(np.mean(moving ** 2))),
        final_position_error_m=end.distance_to(goal),
        final_heading_error_rad=abs(wrap_angle(goal.theta - end.theta)),
        moving_s=float(stamps_s[last] - stamps_s[first]))


def compute_metrics(samples: Sequence[TrackingSample], waypoints: Sequence[Pose2D]) -> TrackingMetrics:
    idx = [s.target_index for s in samples]
    truth = cross_track_errors([s.truth for s in samples], idx, waypoints)
    odom = cross_track_errors([s.estimate for s in samples], idx, waypoints)
    end, goal = samples[-1].truth, waypoints[-1]
    return TrackingMetrics(
        max_deviation_m=float(truth.max()), rmse_m=float(np.sqrt(np.mean(truth ** 2))),
        odom_max_deviation_m=float(odom.max()), odom_rmse_m=float(np.sqrt(np.mean(odom ** 2))),
        final_position_error_m=end.distance_to(goal),
        final_heading_error_rad=abs(wrap_angle(goal.theta - end.theta)))


def _step_with_commands(plant: Plant, step_s: float,
                        pending: deque[tuple[float, np.ndarray]]) -> None:
    """Advance ``plant`` by ``step_s`` [s], applying each pending command when its time comes."""
    end = plant.time_s + step_s
    while plant.time_s < end - 1e-9:
        while pending and pending[0][0] <= plant.time_s + 1e-9:
            plant.command(pending.popleft()[1])
        due = pending[0][0] if pending else end
        plant.step(min(end, max(due, plant.time_s + 1e-3)) - plant.time_s)


def run_tracking(waypoints: Sequence[Pose2D], controller: str | WaypointController = 'seed',
                 noise: str | NoiseProfile = 'ideal', seed: int = 0,
                 params: RobotParams = DEFAULT_ROBOT, *, path_name: str = 'waypoints',
                 max_speed_mps: float = 0.2, position_tolerance_m: float = 0.01,
                 heading_tolerance_rad: float = 0.02,
                 earliest_arrival_s: Sequence[float] | None = None,
                 controller_options: dict | None = None, pose_source: PoseSource | None = None,
                 period_s: float | None = None, period_jitter_s: float = 0.0,
                 timeout_s: float | None = None, loop_delay_s: float = 0.0,
                 tell_delay: bool = True) -> TrackingRun:
    """Run one robot from ``waypoints[0]`` through the rest; see the module docstring.

    ``controller`` is a name (built with ``make_controller``; the tracker gets the noise profile's
    nominal drive model unless ``controller_options`` says otherwise) or a ready controller.
    ``period_jitter_s`` [s] draws each control period uniformly from period +- jitter (a timer on a
    busy computer); the controller always gets the measured dt. ``loop_delay_s`` [s] is a dead time
    of the loop, half on the pose's way to the controller, half on the command's way to the wheels
    (a loaded computer); the controller is told it (``loop_delay_s``, as navigate_server measures
    it) unless ``tell_delay`` is False.
    """
    waypoints = list(waypoints)
    if len(waypoints) < 2:
        raise ValueError('waypoints: need the start pose and at least one target')
    profile = load_noise_profile(noise) if isinstance(noise, str) else noise
    if isinstance(controller, str):
        options = {**controller_options_for(controller, profile), **(controller_options or {})}
        ctrl = make_controller(controller, params, **options)
    else:
        ctrl = controller
    period = params.control_period_s if period_s is None else period_s
    if not 0 <= period_jitter_s < period:
        raise ValueError(f'period_jitter_s must be in [0, {period}), got {period_jitter_s}')
    if not (math.isfinite(loop_delay_s) and 0 <= loop_delay_s <= 10):
        raise ValueError(f'loop_delay_s must be in [0, 10] s, got {loop_delay_s!r}')
    jitter = np.random.default_rng([seed, 1])
    limit = goal_time_limit_s(waypoints, max_speed_mps) if timeout_s is None else timeout_s
    start = waypoints[0]
    plant = Plant(start, profile, seed, params)
    odom = OdometryPoseSource(params)
    odom.reset(plant, start)
    source = pose_source
    if source is not None:
        source.reset(plant, start)          # may let time pass (e.g. a standstill to calibrate)
    t_start = plant.time_s
    ctrl.start(waypoints[1:], start, max_speed_mps=max_speed_mps,
               position_tolerance_m=position_tolerance_m,
               heading_tolerance_rad=heading_tolerance_rad, earliest_arrival_s=earliest_arrival_s)
    rad_per_count = 2.0 * math.pi / params.counts_per_rev
    samples: list[TrackingSample] = []
    counts = plant.encoder_counts().astype(float)
    t_prev = plant.time_s
    dt = period
    reached = False
    seen: deque[tuple[float, Pose2D]] = deque()        # (plant time, estimate) on its way in
    pending: deque[tuple[float, np.ndarray]] = deque()  # (plant time it acts, wheels) on its way out
    while True:
        t = plant.time_s - t_start
        odom_pose = odom.update(plant, dt)
        estimate = odom_pose if source is None else source.update(plant, dt)
        if loop_delay_s > 0:
            seen.append((plant.time_s, estimate))
            while len(seen) > 1 and seen[1][0] <= plant.time_s - loop_delay_s / 2:
                seen.popleft()
            estimate = seen[0][1]
            if tell_delay:
                ctrl.loop_delay_s = loop_delay_s
        new_counts = plant.encoder_counts().astype(float)
        measured = tuple(float(v) for v in (new_counts - counts) * rad_per_count / dt) \
            if samples else (0.0, 0.0, 0.0)
        counts = new_counts
        cmd, status = ctrl.update(estimate, t, dt)
        wheels = np.zeros(3) if status.done else saturate_wheel_speeds(
            inverse_kinematics(cmd.vx, cmd.vy, cmd.wz, params), params=params)
        samples.append(TrackingSample(t, plant.true_pose(), odom_pose, estimate, status.target_index,
                                      measured, tuple(float(w) for w in wheels)))
        if status.done:
            reached = True
            break
        if t >= limit:
            break
        step = period + (jitter.uniform(-period_jitter_s, period_jitter_s)
                         if period_jitter_s > 0 else 0.0)
        if loop_delay_s > 0:
            pending.append((plant.time_s + loop_delay_s / 2, wheels))
            _step_with_commands(plant, step, pending)
        else:
            plant.command(wheels)
            plant.step(step)
        dt = plant.time_s - t_prev
        t_prev = plant.time_s
    run = TrackingRun(path=path_name, controller=getattr(ctrl, 'name', str(controller)),
                      noise=profile.name, seed=seed, waypoints=waypoints, reached=reached,
                      duration_s=samples[-1].t_s, samples=samples)
    run.metrics = compute_metrics(samples, waypoints)
    return run
