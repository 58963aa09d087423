"""A latched member's localization: its own wheels slip against the latch, so feeding them to its
filter turns its fused heading away from the truth (the demo's robot1 ended up in a rack); the
pair's rigid motion of all six wheels (``LatchedMemberWheels``) keeps both members on the truth."""
from __future__ import annotations

import math

import numpy as np
import pytest

from omnifleet_core.docking import CoupledBody, DockGeometry, DockMode, LatchedMemberWheels
from omnifleet_core.estimation import LocalizationFilter, config_for_profile
from omnifleet_core.estimation.measurements import EncoderSample
from omnifleet_core.estimation.ordering import MeasurementOrderer
from omnifleet_core.geometry import Pose2D
from omnifleet_core.kinematics import inverse_kinematics, saturate_wheel_speeds
from omnifleet_core.robot import DEFAULT_ROBOT
from omnifleet_core.sim import FleetPlant
from omnifleet_core.sim.sensors import FleetSensors

DEG = math.pi / 180
Q = DEFAULT_ROBOT.counts_per_rev / (2 * math.pi)


def test_the_projection_keeps_rigid_increments_and_removes_the_fight():
    body = CoupledBody.docked(DockGeometry(DockMode.LATERAL))
    rigid = body.rigid_matrix() / DEFAULT_ROBOT.wheel_radius_m      # wheel rad per pair displacement
    move = rigid @ np.array([0.01, -0.004, 0.02])
    wheels = [LatchedMemberWheels(body, 0), LatchedMemberWheels(body, 1)]
    for w in wheels:
        w.increment(np.zeros(3), np.zeros(3))
    assert wheels[0].increment(move[:3], move[3:]) == pytest.approx(move[:3], abs=1e-12)
    assert wheels[1].increment(move[3:], move[:3]) == pytest.approx(move[3:], abs=1e-12)
    # Robot_a's wheels turning alone, robot_b's still: the pair moved by the least-squares half.
    fight = np.concatenate([move[:3], np.zeros(3)])
    a = LatchedMemberWheels(body, 0)
    a.increment(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='own_scale'):
        LatchedMemberWheels(body, 0, own_scale=(1.0, 0.0, 1.0))
    got = a.increment(fight[:3], fight[3:])
    assert np.linalg.norm(got) < np.linalg.norm(move[:3])
    assert got == pytest.approx((body.rigid_projector() @ fight)[:3], abs=1e-12)
    with pytest.raises(ValueError, match='member'):
        LatchedMemberWheels(body, 2)


def _drive_latched_pair(project: bool, seed: int = 1):
    """A lateral pair (members 0.2 m off the code rows: no fiducials) drives 2.4 m at 0.1 m/s while
    latched, realistic profile; each member's filter is fed its own or the projected wheel increments.
    Returns the worst fused-vs-true (position [m], heading [rad]) error over both members."""
    geometry = DockGeometry(DockMode.LATERAL)
    body = CoupledBody.docked(geometry)
    start = Pose2D(1.1, 1.1, 0.0)          # members at y = 0.95 and 1.25: 0.2 m from the code rows
    poses = body.member_poses(start)
    plant = FleetPlant(list(poses), 'realistic', seed=seed)
    sensors = FleetSensors(plant, seed=seed, encoder_rate_hz=0.0)
    config = config_for_profile(plant.profile)
    # Calibrated robots (omnifleet calibrate, or a robot that has driven a while): the filter knows
    # its wheel radii, so a gyro-against-encoder disagreement cannot be taken up by the radii.
    scales = plant.wheel_radius_m / DEFAULT_ROBOT.wheel_radius_m
    filters = [LocalizationFilter(p, 0.0, config, radius_scale=tuple(scales[i]),
                                  radius_scale_sigma=(0.001,) * 3) for i, p in enumerate(poses)]
    orderers = [MeasurementOrderer(0.2), MeasurementOrderer(0.2)]
    latched = [LatchedMemberWheels(body, 0, scales[0], scales[1]),
               LatchedMemberWheels(body, 1, scales[1], scales[0])]
    fed = [plant.wheel_angle[i].copy() for i in range(2)]
    plant.couple(0, 1)
    worst_pos = worst_yaw = 0.0
    dt = 0.02
    for k in range(int(28.0 / dt)):
        t = k * dt
        # At rest first (the gyro bias is measured standing still), then along the pair's long axis
        # (the demo's carry), 2.4 m.
        twist = (0.0, 0.1, 0.0) if 3.0 <= t < 27.0 else (0.0, 0.0, 0.0)
        for i, cmd in enumerate(body.member_commands(twist, dead_zone=0.1)):
            plant.command(i, saturate_wheel_speeds(inverse_kinematics(*cmd)))
        plant.step(dt)
        angles = [np.floor(plant.wheel_angle[i] * Q) / Q for i in range(2)]   # whole counts
        for i in range(2):
            if project:
                fed[i] = fed[i] + latched[i].increment(angles[i], angles[1 - i])
            else:
                fed[i] = angles[i]
            for m in sensors.take(i):
                if isinstance(m, EncoderSample):
                    continue
                if hasattr(m, 'rate_rad_s'):
                    orderers[i].add_gyro(m.t_s, m.rate_rad_s)
                else:
                    orderers[i].add_fiducial(m)
            orderers[i].add_encoders(plant.time_s, tuple(float(v * Q) for v in fed[i]))
            for m in orderers[i].ready():
                filters[i].add(m)
            est, truth = filters[i].pose, plant.true_pose(i)
            worst_pos = max(worst_pos, math.hypot(est.x - truth.x, est.y - truth.y))
            worst_yaw = max(worst_yaw, abs(math.remainder(est.theta - truth.theta, 2 * math.pi)))
    moved = plant.true_pose(0).distance_to(poses[0])
    assert 2.2 < moved < 2.6, moved
    return worst_pos, worst_yaw


def test_latched_members_localize_on_the_pairs_rigid_motion():
    own_pos, own_yaw = _drive_latched_pair(project=False)
    rigid_pos, rigid_yaw = _drive_latched_pair(project=True)
    # Fed their own wheels (which slip against the latch: motor gains differ by up to 5 %), the
    # filters turn away from the truth: the demo's robot1 turned 30 deg in a 4 m carry.
    # Measured (seed 1): 4.6 deg, 79 mm; seeds 1-6: 1.3-4.6 deg, 54-79 mm.
    assert own_yaw > 2 * DEG and own_pos > 0.04, (own_pos, own_yaw)
    # On the pair's rigid motion fitted to the six wheels' ground displacements (radius scales
    # known): slip and quantization only, over 2.4 m without fiducials, the heading held by the
    # gyro. Measured (seed 1): 4.7 mm, 0.23 deg; seeds 1-6: 2.6-7.7 mm, 0.11-0.36 deg (with
    # nominal radii in the fit instead: 7-16 mm, 0.3-1.0 deg).
    assert rigid_pos < 0.015 and rigid_yaw < 0.75 * DEG, (rigid_pos, rigid_yaw)
