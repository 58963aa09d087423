"""The robot's description: its frames (REP 105), wheel joints and sensor mounts, and its URDF.

Everything here comes from :mod:`omnifleet_core.robot` (wheel radius, centre-to-wheel distance,
footprint) and the kinematics' wheel layout (eq. 5.2: wheel 1 drives along +x, so it sits at -90 deg;
wheels 2 and 3 at +30 and +150 deg), so the URDF a viewer draws is the robot the controllers assume.

Frames of a robot with prefix ``p`` ('robot1/'): ``p base_link`` on the floor under the centre
(x forward, y left, z up), the wheel links ``p wheelN_link`` at the hubs (a continuous joint each,
named like the wheel_states joints: ``p wheelN``), and fixed sensor links: ``p gyro_link`` (z-axis
gyro), ``p floor_camera_link`` (the floor-code camera at the centre, looking down: its z axis points
to the floor, the optical convention), ``p dock_beacon_link`` (the beacon the peer's relative-pose
sensor reads: the readings are of base_link, so it is on the centre line), and the two latches,
``p latch_front_link`` (+x, longitudinal docking: this robot behind another) and
``p latch_right_link`` (-y, lateral docking: this robot on another's +y side).

Transforms are (x, y, z, qx, qy, qz, qw): translation [m] and unit quaternion. No ROS import here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams

WHEEL_NAMES = ('wheel1', 'wheel2', 'wheel3')
# Where each wheel sits around the centre [rad] (its drive direction is 90 deg further on).
WHEEL_ANGLES_RAD = (-math.pi / 2.0, math.pi / 6.0, 5.0 * math.pi / 6.0)
WHEEL_WIDTH_M = 0.022
BODY_HEIGHT_M = 0.12          # chassis plate to top, above the wheel hubs' floor
GYRO_HEIGHT_M = 0.05
CAMERA_HEIGHT_M = 0.02
BEACON_HEIGHT_M = 0.10
LATCH_HEIGHT_M = 0.06

Transform = tuple[float, float, float, float, float, float, float]


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of fixed-axis roll, pitch, yaw [rad] (URDF's rpy, applied x, y, z)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def planar_transform(x: float, y: float, yaw: float) -> Transform:
    """A planar pose (x, y [m], yaw [rad]) as a transform."""
    return (float(x), float(y), 0.0, 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


@dataclass(frozen=True)
class FixedLink:
    """A link fixed to base_link: its name (without prefix) and origin (xyz [m], rpy [rad])."""

    name: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]

    @property
    def transform(self) -> Transform:
        return (*self.xyz, *quaternion_from_rpy(*self.rpy))


def wheel_positions(params: RobotParams = DEFAULT_ROBOT) -> list[tuple[float, float, float]]:
    """Hub centre of each wheel in base_link (x, y, z [m]): L from the centre, at the wheel radius."""
    L, r = params.wheel_base_m, params.wheel_radius_m
    return [(L * math.cos(a), L * math.sin(a), r) for a in WHEEL_ANGLES_RAD]


def wheel_transform(index: int, angle_rad: float, params: RobotParams = DEFAULT_ROBOT) -> Transform:
    """base_link -> wheel link ``index`` (0-based) at wheel angle ``angle_rad``: the joint frame
    (x radially outward) turned about its axis, -x (a positive wheel speed drives the robot along
    the wheel's drive direction, as in the kinematics)."""
    a = WHEEL_ANGLES_RAD[index]
    L = params.wheel_base_m
    x, y, z = L * math.cos(a), L * math.sin(a), params.wheel_radius_m
    cz, sz = math.cos(a / 2), math.sin(a / 2)
    cx, sx = math.cos(-angle_rad / 2), math.sin(-angle_rad / 2)
    # q = qz(a) * qx(-angle)
    return (x, y, z, cz * sx, sz * sx, sz * cx, cz * cx)


def sensor_links(params: RobotParams = DEFAULT_ROBOT) -> list[FixedLink]:
    """The fixed links of the robot's sensors and latches, in base_link."""
    R = params.footprint_radius_m
    return [
        FixedLink('gyro_link', (0.0, 0.0, GYRO_HEIGHT_M), (0.0, 0.0, 0.0)),
        FixedLink('floor_camera_link', (0.0, 0.0, CAMERA_HEIGHT_M), (math.pi, 0.0, 0.0)),
        FixedLink('dock_beacon_link', (0.0, 0.0, BEACON_HEIGHT_M), (0.0, 0.0, 0.0)),
        FixedLink('latch_front_link', (R, 0.0, LATCH_HEIGHT_M), (0.0, 0.0, 0.0)),
        FixedLink('latch_right_link', (0.0, -R, LATCH_HEIGHT_M), (0.0, 0.0, -math.pi / 2.0)),
    ]


def _f(v: float) -> str:
    return f'{v:.6g}'


def _origin(xyz, rpy) -> str:
    return (f'<origin xyz="{" ".join(_f(v) for v in xyz)}" '
            f'rpy="{" ".join(_f(v) for v in rpy)}"/>')


def urdf(prefix: str = '', params: RobotParams = DEFAULT_ROBOT, name: str = 'omnifleet_robot') -> str:
    """The URDF (XML text) of one robot whose frames carry ``prefix`` ('robot1/'): base_link with the
    round body, three continuous wheel joints ``<prefix>wheelN`` (the wheel_states joint names) and
    the fixed sensor and latch links."""
    r, R = params.wheel_radius_m, params.footprint_radius_m
    base = f'{prefix}base_link'
    lines = ['<?xml version="1.0"?>', f'<robot name={quoteattr(name)}>',
             '  <material name="body"><color rgba="0.25 0.45 0.85 1"/></material>',
             '  <material name="wheel"><color rgba="0.15 0.15 0.15 1"/></material>',
             '  <material name="sensor"><color rgba="0.9 0.6 0.1 1"/></material>',
             f'  <link name={quoteattr(base)}>',
             '    <visual>',
             f'      {_origin((0.0, 0.0, r + BODY_HEIGHT_M / 2), (0.0, 0.0, 0.0))}',
             f'      <geometry><cylinder radius="{_f(R)}" length="{_f(BODY_HEIGHT_M)}"/></geometry>',
             '      <material name="body"/>',
             '    </visual>',
             '    <collision>',
             f'      {_origin((0.0, 0.0, r + BODY_HEIGHT_M / 2), (0.0, 0.0, 0.0))}',
             f'      <geometry><cylinder radius="{_f(R)}" length="{_f(BODY_HEIGHT_M)}"/></geometry>',
             '    </collision>',
             '  </link>']
    for i, wheel in enumerate(WHEEL_NAMES):
        link = f'{prefix}{wheel}_link'
        xyz = wheel_positions(params)[i]
        lines += [f'  <link name={quoteattr(link)}>',
                  '    <visual>',
                  # a cylinder's axis is its z: turn it onto the joint's x axis (the axle)
                  f'      {_origin((0.0, 0.0, 0.0), (0.0, math.pi / 2, 0.0))}',
                  f'      <geometry><cylinder radius="{_f(r)}" length="{_f(WHEEL_WIDTH_M)}"/></geometry>',
                  '      <material name="wheel"/>',
                  '    </visual>',
                  '  </link>',
                  f'  <joint name={quoteattr(prefix + wheel)} type="continuous">',
                  f'    <parent link={quoteattr(base)}/>',
                  f'    <child link={quoteattr(link)}/>',
                  f'    {_origin(xyz, (0.0, 0.0, WHEEL_ANGLES_RAD[i]))}',
                  '    <axis xyz="-1 0 0"/>',
                  '  </joint>']
    for s in sensor_links(params):
        link = f'{prefix}{s.name}'
        lines += [f'  <link name={quoteattr(link)}>',
                  '    <visual>',
                  '      <geometry><box size="0.02 0.02 0.01"/></geometry>',
                  '      <material name="sensor"/>',
                  '    </visual>',
                  '  </link>',
                  f'  <joint name={quoteattr(link + "_joint")} type="fixed">',
                  f'    <parent link={quoteattr(base)}/>',
                  f'    <child link={quoteattr(link)}/>',
                  f'    {_origin(s.xyz, s.rpy)}',
                  '  </joint>']
    lines.append('</robot>')
    return '\n'.join(lines) + '\n'
