"""Path tracker: follows the segments between waypoints, not the next point (ours, not the report's).

Each 50 ms tick, with the measured pose (x, y, theta) and dt:
  1. Reference: a point moves along the polyline with a velocity profile (control/profile.py:
     acceleration limit, slow corners, stop at the end, timed waypoints respected).
  2. Errors in the reference segment's frame: along-track e_t and cross-track e_n of the reference
     point relative to the robot, heading error e_theta.
  3. Feedforward that inverts the motor lag (time constant ``motor_time_constant_s``): the wheels follow
     a command with a first-order lag, so the command held over the next tick is the average of
     v + tau dv/dt of the reference over that tick (body frame); this is exact on ramps, at stops and
     at corners, where a simple time shift would overshoot by a tau^2 / 2. Plus feedback:
         v_world = v_ff + k_along e_t t + k_cross e_n n + k_i integral(e) dt,
         w = w_ff + k_heading e_theta + k_i_heading integral(e_theta) dt,
     the integrals (world frame, clamped, frozen while saturated) remove what the drive model misses:
     an unknown dead zone, a wheel that sticks near zero speed.
     The world velocity is turned into the body frame at the heading the robot will have when the
     command acts (measured heading + the reference's turn over the prediction horizon).
  4. Drive model: motor lag tau, PWM dead zone z and each wheel's gain. The nominal tau and z are
     options (the noise profile's values, or the robot's datasheet); control/drive_model.py identifies
     the actual ones on line (a bank of candidate (tau, z) models with per-wheel gains, compared on
     the wheel angle increments measured by the pose change) and the tracker inverts the model it
     picks: gains divided out, dead zone inverted per wheel,
         w_cmd = sign(w) (z w0 + (1 - z)|w|)   (w0 the no-load speed; linear through 0 for |w| < 0.05),
     lag inverted by the feedforward of step 3.
  5. Saturation: the twist is split into the along-track part (feedforward + along-track feedback) and
     the correction (cross-track + heading); the along-track part alone is scaled down until every
     wheel is within its limit, and the reference slows by the same factor, so the robot slows down
     on the path instead of leaving it.
  6. Loop delay: with a round trip ``loop_delay_s`` (set by the caller, control/delay.py) beyond
     ``delay_margin_s``, the feedback gains and the speed are scaled by delay_margin_s / loop_delay_s
     (``delay_scale``) and the drive identifier pauses: with k_cross 4/s a round trip of 0.4 s (a
     serial robot on a machine at load 40) made the robot swing 0.1 m across an aisle.
The target index advances when the robot passes the end of its segment (or is nearer the next segment
once the reference is on it). Done: the reference rests on the last waypoint, the robot is within the
position and heading tolerances, and it is within ``settle_m`` of the goal or has had ``settle_time_s``
to get there: from then on the command is zero, and the goal is done once the robot has stopped (pose
change below ``stopped_speed_mps``).
"""
from __future__ import annotations

import copy
import math

import numpy as np

from omnifleet_core.control.base import (ControlCommand, ControlStatus, WaypointController, register,
                                         signed_cross_track)
from omnifleet_core.control.drive_model import (DriveIdentifier, dead_zone_command,
                                                usable_wheel_speed)
from omnifleet_core.control.profile import PathProfile, ReferenceState
from omnifleet_core.geometry import Pose2D, wrap_angle
from omnifleet_core.kinematics import forward_kinematics, inverse_kinematics
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


class TrackerController(WaypointController):
    """Segment tracker: velocity profile, lag-inverting feedforward, identified drive model."""

    name = 'tracker'

    def __init__(self, params: RobotParams = DEFAULT_ROBOT, accel_mps2: float = 0.5,
                 corner_jump_mps: float = 0.02, k_along: float = 3.0, k_cross: float = 4.0,
                 k_heading: float = 3.0, k_integral: float = 1.5, k_integral_heading: float = 1.0,
                 integral_limit_mps: float = 0.04, motor_time_constant_s: float = 0.0,
                 pwm_dead_zone: float = 0.0, adapt_wheel_gains: bool = True,
                 identify_drive: bool = True, gain_forgetting: float = 0.995,
                 wheel_budget: float = 0.8,
                 max_lead_m: float = 0.02, stopped_speed_mps: float = 0.005,
                 settle_m: float = 0.001, settle_time_s: float = 1.0,
                 delay_margin_s: float = 0.25):
        super().__init__(params)
        for name, value in (('accel_mps2', accel_mps2), ('corner_jump_mps', corner_jump_mps),
                            ('max_lead_m', max_lead_m), ('delay_margin_s', delay_margin_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        for name, value in (('k_along', k_along), ('k_cross', k_cross), ('k_heading', k_heading),
                            ('k_integral', k_integral), ('k_integral_heading', k_integral_heading),
                            ('integral_limit_mps', integral_limit_mps),
                            ('motor_time_constant_s', motor_time_constant_s)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        if not 0 <= pwm_dead_zone < 1:
            raise ValueError(f'pwm_dead_zone must be in [0, 1), got {pwm_dead_zone!r}')
        if not 0 < wheel_budget <= 1:
            raise ValueError(f'wheel_budget must be in (0, 1], got {wheel_budget!r}')
        if not 0 < gain_forgetting <= 1:
            raise ValueError(f'gain_forgetting must be in (0, 1], got {gain_forgetting!r}')
        self.accel_mps2 = accel_mps2
        self.corner_jump_mps = corner_jump_mps
        self.k_along, self.k_cross, self.k_heading = k_along, k_cross, k_heading
        self.k_integral, self.k_integral_heading = k_integral, k_integral_heading
        self.integral_limit_mps = integral_limit_mps
        self.tau_s = motor_time_constant_s
        self.dead_zone = pwm_dead_zone
        self.adapt_wheel_gains = adapt_wheel_gains
        self.identify_drive = identify_drive
        self.gain_forgetting = gain_forgetting
        self.wheel_budget = wheel_budget
        self.max_lead_m = max_lead_m
        self.stopped_speed_mps = stopped_speed_mps
        self.settle_m = settle_m
        self.settle_time_s = settle_time_s
        self.delay_margin_s = delay_margin_s
        if usable_wheel_speed(params.max_wheel_speed_rad_s, pwm_dead_zone,
                              params.no_load_speed_rad_s) <= 0:
            raise ValueError('pwm_dead_zone leaves no usable wheel speed below the limit')
        self.profile: PathProfile | None = None
        self._on_start()

    # State --------------------------------------------------------------------------------------
    def _on_start(self) -> None:
        self.ref = ReferenceState()
        # The drive belongs to the robot, not to the goal: what was identified is kept across start().
        if getattr(self, 'drive', None) is None:
            self.drive = DriveIdentifier(self.params.no_load_speed_rad_s, self.tau_s, self.dead_zone,
                                         identify=self.identify_drive,
                                         forgetting=self.gain_forgetting)
        self.drive.assume_at_rest()
        self._last_sent = np.zeros(3)           # wheel commands sent last tick [rad/s]
        self._last_pose: Pose2D | None = None
        self._speed_scale = 1.0
        self._integral = np.zeros(3)             # world-frame integral of (ex, ey, e_theta) [m s, rad s]
        self._finished_at_s: float | None = None
        self.profile = None
        if self.waypoints:
            self.profile = PathProfile(
                self.start_pose, self.waypoints, self.max_speed_mps, self.accel_mps2,
                self.corner_jump_mps,
                self.wheel_budget * self.wheel_limit_rad_s * self.params.wheel_radius_m,
                self.params.wheel_base_m)

    # Drive model --------------------------------------------------------------------------------
    @property
    def gains(self) -> np.ndarray:
        """Estimated wheel gains (actual / commanded speed beyond the dead zone)."""
        return self.drive.gains if self.adapt_wheel_gains else np.ones(3)

    @property
    def wheel_limit_rad_s(self) -> float:
        """Largest linearised wheel speed whose dead-zone-inverted command is within the limit."""
        dz = self.drive.dead_zone if hasattr(self, 'drive') else self.dead_zone
        return usable_wheel_speed(self.params.max_wheel_speed_rad_s, dz,
                                  self.params.no_load_speed_rad_s)

    @property
    def delay_scale(self) -> float:
        """Factor in (0, 1] on the feedback gains and the speed for the measured loop delay: 1 up
        to ``delay_margin_s`` of round trip, then ``delay_margin_s / loop_delay_s``. A feedback loop
        of gain k [1/s] with a dead time tau oscillates as k tau nears pi/2 (k_cross 4/s: tau 0.4 s,
        a loaded machine's serial robot): the product is held at its value at the margin."""
        delay = self.loop_delay_s
        return self.delay_margin_s / delay if math.isfinite(delay) and delay > self.delay_margin_s \
            else (1.0 if math.isfinite(delay) else 0.0)

    def _observe_drive(self, pose: Pose2D, dt_s: float) -> None:
        """Feed the drive identifier last tick's wheel commands and the wheel angle increments
        measured by the pose change (inverse kinematics of the body displacement along the arc)."""
        if self._last_pose is None or dt_s <= 0:
            return
        rel = pose.relative_to(self._last_pose)
        dth = rel.theta
        if abs(dth) > 1e-9:
            a, b = math.sin(dth) / dth, (1 - math.cos(dth)) / dth
        else:
            a, b = 1.0, dth / 2
        norm = a * a + b * b
        dx, dy = (a * rel.x + b * rel.y) / norm, (-b * rel.x + a * rel.y) / norm
        measured = inverse_kinematics(dx, dy, dth, self.params)     # wheel angle increments [rad]
        self.drive.observe(self._last_sent, measured, dt_s)

    def _dead_zone_command(self, linear: np.ndarray) -> np.ndarray:
        return dead_zone_command(linear, self.drive.dead_zone, self.params.no_load_speed_rad_s)

    # Geometry -----------------------------------------------------------------------------------
    def _advance_index(self, pose: Pose2D) -> None:
        """Advance the target index past segments the robot has finished: it passed the segment's
        end, or the reference has moved on and a later segment (up to the reference's) is nearer."""
        last = len(self.waypoints) - 1
        segments = self.profile.segments
        while self.index < last:
            seg = segments[self.index]
            tangent = seg.tangent()
            if tangent is None or (pose.x - seg.start.x) * tangent[0] \
                    + (pose.y - seg.start.y) * tangent[1] < seg.length_m:
                break
            self.index += 1
        if self.ref.segment > self.index:
            best, best_d = self.index, math.inf
            for j in range(self.index, min(self.ref.segment, last) + 1):
                d = abs(signed_cross_track(pose, segments[j].start, segments[j].end))
                if d <= best_d + 1e-9:
                    best, best_d = j, d
            self.index = best

    def _timing_cap(self, t_s: float) -> float:
        """Reference speed cap so that no waypoint is reached before its earliest arrival time."""
        if not self.earliest_arrival_s:
            return math.inf
        cap = math.inf
        d = 0.0
        for j in range(self.ref.segment, len(self.profile.segments)):
            seg = self.profile.segments[j]
            d += seg.effective_m - (self.ref.u_m if j == self.ref.segment else 0.0)
            left = self.earliest_arrival_s[j] - t_s
            if left > 0:
                cap = min(cap, d / left)
        return cap

    # Control ------------------------------------------------------------------------------------
    def update(self, pose: Pose2D, t_s: float, dt_s: float) -> tuple[ControlCommand, ControlStatus]:
        profile = self.profile
        first = self._last_pose is None
        g = self.delay_scale
        if g >= 1:
            # The identifier pairs each tick's pose change with the command sent the tick before:
            # with a longer dead time it would learn a wrong drive model (and keep it).
            self._observe_drive(pose, dt_s)
        moving = self._last_pose is None or dt_s <= 0 or (
            pose.distance_to(self._last_pose) / dt_s > self.stopped_speed_mps
            or abs(wrap_angle(pose.theta - self._last_pose.theta)) * self.params.wheel_base_m / dt_s
            > self.stopped_speed_mps)
        self._last_pose = pose
        if first:
            dt_s = 0.0                # the first tick: the reference starts now
        # 1. Reference at t_s, slowed by the lead limit and last tick's saturation.
        ref_pose0 = profile.pose(self.ref)
        seg0 = profile.segments[self.ref.segment]
        lead = self._along(seg0, ref_pose0, pose)
        lead_scale = max(0.0, min(1.0, 2.0 - lead / (0.5 * self.max_lead_m)))
        cap = self._timing_cap(t_s)
        if g < 1:
            cap = min(cap, g * self.max_speed_mps)
        if self._speed_scale < 1:
            cap = min(cap, self._speed_scale * self.ref.speed_mps)
        if lead_scale < 1:
            cap = min(cap, lead_scale * (self.ref.speed_mps + self.accel_mps2 * dt_s))
        previous_segment = self.ref.segment
        profile.advance(self.ref, dt_s, cap)
        if self.ref.segment != previous_segment:
            self._on_corner(previous_segment, self.ref.segment)
        if self.ref.finished and self._finished_at_s is None:
            self._finished_at_s = t_s
        self._advance_index(pose)
        ref_pose = profile.pose(self.ref)
        seg = profile.segments[self.ref.segment]
        # 2. Errors in the reference segment's frame.
        ex, ey = ref_pose.x - pose.x, ref_pose.y - pose.y
        tangent = seg.tangent() or self._fallback_tangent()
        e_t = ex * tangent[0] + ey * tangent[1]
        e_n = -ex * tangent[1] + ey * tangent[0]
        e_th = wrap_angle(ref_pose.theta - pose.theta)
        # 3. Feedforward: the lag-inverting command over the next hold, plus feedback.
        hold = min(2.0, max(0.5, dt_s / self.params.control_period_s)) * self.params.control_period_s \
            if dt_s > 0 else self.params.control_period_s
        ff_body, turn_mid = self._feedforward(pose, ref_pose, t_s, hold)
        along_x = g * self.k_along * e_t * tangent[0]
        along_y = g * self.k_along * e_t * tangent[1]
        if self._speed_scale >= 1 and dt_s > 0:
            self._integral += np.array([ex, ey, e_th]) * dt_s
            self._clamp_integral()
        corr_x = g * (-self.k_cross * e_n * tangent[1] + self.k_integral * self._integral[0])
        corr_y = g * (self.k_cross * e_n * tangent[0] + self.k_integral * self._integral[1])
        wz_corr = g * (self.k_heading * e_th + self.k_integral_heading * self._integral[2])
        heading = pose.theta + turn_mid
        c, s = math.cos(heading), math.sin(heading)
        a_body = (ff_body[0] + c * along_x + s * along_y, ff_body[1] - s * along_x + c * along_y,
                  ff_body[2])
        b_body = (c * corr_x + s * corr_y, -s * corr_x + c * corr_y, wz_corr)
        # 4./5. Wheel space: divide out the gains, scale the along-track part to the limit.
        gains = self.gains
        wa = inverse_kinematics(*a_body, self.params) / gains
        wb = inverse_kinematics(*b_body, self.params) / gains
        scale, b_scale = self._saturation_scale(wa, wb)
        self._speed_scale = scale
        linear = scale * wa + b_scale * wb
        error_m = pose.distance_to(self.waypoints[-1])
        settled = error_m < self.settle_m or t_s - (self._finished_at_s or t_s) >= self.settle_time_s
        arrived = (self.ref.finished and error_m < self.position_tolerance_m and settled
                   and abs(wrap_angle(self.waypoints[-1].theta - pose.theta)) < self.heading_tolerance_rad)
        if arrived:
            # Within tolerance and out of settling time: stop, and finish once stopped. Corrections
            # here through a wrong drive model could keep the robot hunting around the goal forever.
            self.index = len(self.waypoints) - 1
            self._last_sent = np.zeros(3)
            return ControlCommand(), self.status(pose, not moving)
        wheels = self._dead_zone_command(linear)
        self._last_sent = wheels
        vx, vy, wz = forward_kinematics(wheels, self.params)
        return ControlCommand(vx, vy, wz), self.status(pose, False)

    def _feedforward(self, pose: Pose2D, ref_pose: Pose2D, t_s: float,
                     hold_s: float) -> tuple[tuple[float, float, float], float]:
        """The body twist to hold over the next ``hold_s`` [s] so that the lagging wheels follow the
        reference, and the reference's turn [rad] to the middle of the hold.

        A first-order lag y' = (u - y) / tau is inverted by u = v + tau v'; averaged over the hold
        (the command is constant over it): u = mean(v) + tau (v_end - v_start) / hold, in the body
        frame (the wheels turn with the robot), at the measured heading advanced by the reference's
        turn. The average holds corners and stops exactly (v' has steps and jumps there).
        """
        profile = self.profile
        state = copy.copy(self.ref)
        offset = pose.theta - ref_pose.theta

        def body(twist: tuple[float, float, float], theta_ref: float) -> np.ndarray:
            th = theta_ref + offset
            c, s = math.cos(th), math.sin(th)
            return np.array([c * twist[0] + s * twist[1], -s * twist[0] + c * twist[1], twist[2]])

        v_start = body(profile.twist(state), ref_pose.theta)
        # One step of the hold, exactly as the reference itself will be advanced next tick.
        profile.advance(state, hold_s, self._timing_cap(t_s + hold_s))
        after = profile.pose(state)
        turn = wrap_angle(after.theta - ref_pose.theta)
        turn_mid = 0.5 * turn
        mean = body(((after.x - ref_pose.x) / hold_s, (after.y - ref_pose.y) / hold_s,
                     turn / hold_s), ref_pose.theta + turn_mid)
        v_end = body(profile.twist(state), after.theta)
        u = mean + (self.drive.tau_s / hold_s) * (v_end - v_start)
        return (float(u[0]), float(u[1]), float(u[2])), turn_mid

    def _saturation_scale(self, wa: np.ndarray, wb: np.ndarray) -> tuple[float, float]:
        """Largest s in [0, 1] with |s wa + wb| <= limit on every wheel; if even wb alone exceeds the
        limit, (0, factor that brings wb within it)."""
        limit = self.wheel_limit_rad_s
        peak_b = float(np.abs(wb).max())
        if peak_b >= limit:
            return 0.0, limit / peak_b
        s = 1.0
        for a, b in zip(wa.tolist(), wb.tolist()):
            if abs(s * a + b) > limit:
                bound = (math.copysign(limit, a) - b) / a     # where s a + b hits the limit
                s = min(s, max(0.0, bound))
        return s, 1.0

    def _on_corner(self, old: int, new: int) -> None:
        """The reference turned a corner: the position integral learnt a bias of the old direction
        of travel, which does not hold for the new one; keep it only across gentle corners."""
        t0 = self.profile.segments[old].tangent()
        t1 = self.profile.segments[new].tangent()
        if t0 is None or t1 is None or t0[0] * t1[0] + t0[1] * t1[1] < math.cos(math.radians(20)):
            self._integral[:2] = 0.0

    def _clamp_integral(self) -> None:
        """Keep the integral terms within integral_limit_mps (and its rim-speed equivalent)."""
        if self.k_integral > 0:
            norm = math.hypot(self._integral[0], self._integral[1]) * self.k_integral
            if norm > self.integral_limit_mps:
                self._integral[:2] *= self.integral_limit_mps / norm
        if self.k_integral_heading > 0:
            bound = self.integral_limit_mps / self.params.wheel_base_m / self.k_integral_heading
            self._integral[2] = max(-bound, min(bound, self._integral[2]))

    def _fallback_tangent(self) -> tuple[float, float]:
        """For a turn in place: the tangent of the nearest earlier translating segment, else +x."""
        for j in range(self.ref.segment, -1, -1):
            t = self.profile.segments[j].tangent()
            if t is not None:
                return t
        return (1.0, 0.0)

    @staticmethod
    def _along(seg, ref_pose: Pose2D, pose: Pose2D) -> float:
        """How far [m] the reference is ahead of the robot along the segment."""
        t = seg.tangent()
        if t is None:
            return 0.0
        return (ref_pose.x - pose.x) * t[0] + (ref_pose.y - pose.y) * t[1]


register('tracker', TrackerController)
