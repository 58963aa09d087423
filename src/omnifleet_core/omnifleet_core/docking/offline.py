"""Offline docking runs over the simulator, no ROS (the benchmark's and the tests' loop).

``run_docking``: robot_a stands at ``pose_a``; robot_b starts at its staging pose plus a first-stage
error (what the coarse, planned approach left: offsets in robot_a's frame and a heading error). Every
control period (50 ms): robot_b's wheel odometry gives its increment, the relative-pose sensor's
readings that fell due are handed over, the docking sequence returns robot_b's twist, inverse
kinematics gives the wheel speeds, and the plant runs the period (in 5 ms steps within 1 cm of
contact), the simulated latch checking for contact after each. The run ends latched, failed, or at ``timeout_s``. Ground-truth
errors are those at the moment of latching.

``run_coupled_path``: a latched pair follows waypoints for its reference point with one controller;
the pair pose comes from ``PairOdometry`` over all six encoders (with ``gyro``: its rotation from
robot_a's gyro, docking/gyro.py, the bias estimated over ``standstill_s`` of standing before the
path, as robot_a stands through its dock); each member's wheel speeds come from the pair twist at
its offset (``CoupledBody.member_commands``). The pair's body is the nominal docked one; the plant's
true body is that composed with ``body_error`` (robot_b's true pose in its estimated one: what the
latch froze against what the relative-pose sensor estimated).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from omnifleet_core.control.base import make_controller
from omnifleet_core.docking.alignment import AlignerConfig
from omnifleet_core.docking.coupled import CoupledBody, PairOdometry
from omnifleet_core.docking.geometry import DockErrors, DockGeometry, DockMode
from omnifleet_core.docking.gyro import GyroBias, Standstill
from omnifleet_core.docking.latch import LatchEvent, SimulatedLatch
from omnifleet_core.docking.sensor import RelativePoseSensor
from omnifleet_core.docking.sequence import DockError, DockingSequence, DockState, SequenceConfig
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics, saturate_wheel_speeds
from omnifleet_core.odometry import WheelOdometry
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams
from omnifleet_core.sim.noise import NoiseProfile, load_noise_profile
from omnifleet_core.sim.plant import FleetPlant
from omnifleet_core.sim.sensors import FleetSensors
from omnifleet_core.tracking import TrackingMetrics, compute_metrics, TrackingSample


@dataclass
class DockingRun:
    mode: DockMode
    seed: int
    first_stage_error: Pose2D
    success: bool
    error_code: DockError
    message: str
    retries: int
    duration_s: float                        # from the start of the fine stage to latch (or end)
    truth_at_latch: DockErrors | None        # ground truth at the moment of latching
    estimate_at_latch: DockErrors | None
    bumps: int
    misses: list[str] = field(default_factory=list)


def run_docking(mode: DockMode | int, first_stage_error: Pose2D, noise: str | NoiseProfile = 'realistic',
                seed: int = 0, params: RobotParams = DEFAULT_ROBOT,
                pose_a: Pose2D = Pose2D(1.0, 1.0, 0.3), sequence: SequenceConfig = SequenceConfig(),
                aligner: AlignerConfig | None = None, timeout_s: float = 120.0,
                period_s: float = 0.05, latch_step_s: float = 0.005) -> DockingRun:
    profile = load_noise_profile(noise) if isinstance(noise, str) else noise
    geometry = DockGeometry(mode, params)
    staging = geometry.staging_offset
    start_rel = Pose2D(staging.x + first_stage_error.x, staging.y + first_stage_error.y,
                       first_stage_error.theta)
    plant = FleetPlant([pose_a, pose_a.compose(start_rel)], profile, seed, params)
    latch = SimulatedLatch(plant, 0, 1, geometry)
    latch.arm()
    sensor = RelativePoseSensor(seed, params=params)
    if aligner is None:
        aligner = AlignerConfig(pwm_dead_zone=profile.pwm_dead_zone)
    seq = DockingSequence(geometry, sequence, aligner, params)
    odom = WheelOdometry(params, Pose2D())
    odom.update(plant.encoder_counts(1))
    last_odom = odom.pose
    t0 = plant.time_s
    truth = estimate = None
    status = None
    while plant.time_s - t0 < timeout_s:
        pose_b = odom.update(plant.encoder_counts(1), period_s)
        increment = pose_b.relative_to(last_odom)
        last_odom = pose_b
        readings = sensor.poll(plant.time_s, plant.true_pose(0), plant.true_pose(1))
        cmd, status = seq.update(plant.time_s - t0, increment, readings, latch.engaged)
        if status.done:
            break
        plant.command(1, saturate_wheel_speeds(inverse_kinematics(cmd.vx, cmd.vy, cmd.wz, params),
                                               params=params))
        plant.stop(0)
        # Fine steps only near contact (a period moves robot_b at most 4 mm at 0.08 m/s).
        fine = latch.true_errors().gap_m < 0.01
        for _ in range(max(1, round(period_s / latch_step_s)) if fine else 1):
            plant.step(latch_step_s if fine else period_s)
            if latch.update() is LatchEvent.ENGAGED:
                truth = latch.contacts[-1].errors
                estimate = seq.aligner.errors(seq.estimate) if seq.estimate is not None else None
                plant.stop(1)
    success = status is not None and status.state is DockState.COUPLED
    code = status.error_code if status is not None and status.done else DockError.UNKNOWN
    message = status.message if status is not None and status.done else \
        f'not docked within {timeout_s:.0f} s'
    return DockingRun(geometry.mode, seed, first_stage_error, success, code if not success else
                      DockError.NONE, message if not success else '', seq.retry,
                      plant.time_s - t0, truth, estimate, latch.bumps, list(seq.misses))


@dataclass
class CoupledRun:
    reached: bool
    duration_s: float
    metrics: TrackingMetrics
    fight_rms_rad_s: float       # RMS over the run of the plant's per-step fight figure
    fight_max_rad_s: float
    truth: Pose2D                # the pair's true pose at the end (robot_a's true pose, estimated body)
    estimate: Pose2D             # its estimated pose then
    gyro_bias_sigma_rad_s: float | None = None   # the bias estimate's sigma at the path's start


def run_coupled_path(waypoints: Sequence[Pose2D], mode: DockMode | int = DockMode.LATERAL,
                     noise: str | NoiseProfile = 'realistic', seed: int = 0,
                     controller: str = 'tracker', params: RobotParams = DEFAULT_ROBOT,
                     max_speed_mps: float = 0.2, position_tolerance_m: float = 0.01,
                     heading_tolerance_rad: float = 0.02, timeout_s: float = 200.0,
                     body_error: Pose2D = Pose2D(), gyro: bool = False,
                     standstill_s: float = 0.0) -> CoupledRun:
    """The pair's reference point follows ``waypoints[1:]`` from ``waypoints[0]``."""
    profile = load_noise_profile(noise) if isinstance(noise, str) else noise
    geometry = DockGeometry(mode, params)
    body = CoupledBody.docked(geometry)
    start = waypoints[0]
    pa, pb = body.member_poses(start)
    plant = FleetPlant([pa, pb.compose(body_error)], profile, seed, params)
    coupling = plant.couple(0, 1)
    period = params.control_period_s
    sensors = FleetSensors(plant, encoder_rate_hz=0.0, gyro_means=True) if gyro else None
    bias = GyroBias() if gyro else None
    still = Standstill()

    def rotation() -> float | None:
        """The gyro's bias-corrected rotation over the last period, or None without the gyro."""
        if sensors is None:
            return None
        sensors.take(0)                            # the camera's sightings: not used here
        standing = still.update(plant.time_s, np.concatenate([plant.encoder_counts(0),
                                                              plant.encoder_counts(1)]))
        mean = sensors.take_gyro_mean(0)
        return 0.0 if mean is None else bias.rotation(mean[0], mean[1], standing)
    t_stand = plant.time_s
    while plant.time_s - t_stand < standstill_s - 1e-9:
        plant.step(period)
        rotation()
    options = {}
    if controller == 'tracker':
        # The drive's lag is the same for the pair; the dead zone is compensated per member wheel
        # below; gain adaptation and drive identification model one robot's three wheels, so they
        # are off for the pair.
        options = {'motor_time_constant_s': profile.motor_time_constant_s, 'pwm_dead_zone': 0.0,
                   'adapt_wheel_gains': False, 'identify_drive': False}
    ctrl = make_controller(controller, params, **options)
    ctrl.start(list(waypoints[1:]), start, max_speed_mps, position_tolerance_m, heading_tolerance_rad)
    odom = PairOdometry(body, start, plant.encoder_counts(0), plant.encoder_counts(1))
    bias_sigma = bias.sigma_rad_s if bias is not None else None
    samples: list[TrackingSample] = []
    reached = False
    t0 = plant.time_s
    while plant.time_s - t0 < timeout_s:
        t = plant.time_s - t0
        pose = odom.update(plant.encoder_counts(0), plant.encoder_counts(1), rotation())
        cmd, status = ctrl.update(pose, t, period)
        truth = body.pair_pose_from_a(plant.true_pose(0))
        samples.append(TrackingSample(t, truth, pose, pose, status.target_index, (0.0, 0.0, 0.0),
                                      (0.0, 0.0, 0.0)))
        if status.done:
            reached = True
            break
        ta, tb = body.member_commands((cmd.vx, cmd.vy, cmd.wz), profile.pwm_dead_zone)
        plant.command(0, inverse_kinematics(*ta, params))
        plant.command(1, inverse_kinematics(*tb, params))
        plant.step(period)
    plant.stop(0)
    plant.stop(1)
    metrics = compute_metrics(samples, list(waypoints))
    rms = math.sqrt(coupling.fight_sum_sq / coupling.fight_samples) if coupling.fight_samples else 0.0
    if sensors is not None:
        sensors.detach()
    return CoupledRun(reached, samples[-1].t_s, metrics, rms, coupling.fight_max_rad_s,
                      body.pair_pose_from_a(plant.true_pose(0)), odom.pose, bias_sigma)


def random_first_stage_errors(n: int, seed: int = 0, position_m: float = 0.10,
                              heading_rad: float = math.radians(10.0)) -> list[Pose2D]:
    """``n`` first-stage errors drawn uniformly within +-position_m on x and y and +-heading_rad."""
    rng = np.random.default_rng([seed, 0xF1257])
    draws = rng.uniform(-1.0, 1.0, (n, 3))
    return [Pose2D(float(d[0] * position_m), float(d[1] * position_m), float(d[2] * heading_rad))
            for d in draws]
