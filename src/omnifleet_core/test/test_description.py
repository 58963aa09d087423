"""The robot description: URDF from the robot constants, wheel joints that turn as the kinematics say."""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from omnifleet_core import description
from omnifleet_core.kinematics import wheel_matrix
from omnifleet_core.robot import DEFAULT_ROBOT, RobotParams


def _rotation(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize('params', [DEFAULT_ROBOT, RobotParams(wheel_radius_m=0.035, wheel_base_m=0.13)])
def test_urdf_wheels_match_the_robot_constants(params):
    root = ET.fromstring(description.urdf('robot7/', params))
    links = {link.get('name'): link for link in root.findall('link')}
    joints = {j.get('name'): j for j in root.findall('joint')}
    for i, wheel in enumerate(description.WHEEL_NAMES):
        joint = joints[f'robot7/{wheel}']
        assert joint.get('type') == 'continuous'
        assert joint.find('parent').get('link') == 'robot7/base_link'
        child = joint.find('child').get('link')
        xyz = [float(v) for v in joint.find('origin').get('xyz').split()]
        a = description.WHEEL_ANGLES_RAD[i]
        assert xyz == pytest.approx([params.wheel_base_m * math.cos(a),
                                     params.wheel_base_m * math.sin(a), params.wheel_radius_m],
                                    abs=1e-6)
        assert math.hypot(xyz[0], xyz[1]) == pytest.approx(params.wheel_base_m, abs=1e-6)
        radius = float(links[child].find('visual/geometry/cylinder').get('radius'))
        assert radius == pytest.approx(params.wheel_radius_m, abs=1e-9)
    # Wheels 120 degrees apart.
    angles = sorted(math.degrees(a) % 360 for a in description.WHEEL_ANGLES_RAD)
    assert np.diff(angles) == pytest.approx([120, 120])
    for link in description.sensor_links(params):
        assert joints[f'robot7/{link.name}_joint'].get('type') == 'fixed'
    body = links['robot7/base_link'].find('visual/geometry/cylinder')
    assert float(body.get('radius')) == pytest.approx(params.footprint_radius_m)


def test_a_positive_wheel_angle_drives_along_the_kinematics_drive_direction():
    """A wheel turning by +d_phi moves its contact point by -r d_phi along the row of eq. (5.2)
    (so the floor pushes the robot along +row): the URDF's wheel joints spin the way the wheels do."""
    p = DEFAULT_ROBOT
    rows = wheel_matrix(p.wheel_base_m)
    for i in range(3):
        t0 = description.wheel_transform(i, 0.0, p)
        t1 = description.wheel_transform(i, 1e-6, p)
        hub = np.array(t0[:3])
        assert hub == pytest.approx(description.wheel_positions(p)[i])
        contact0 = _rotation(t0[3:]) @ [0, 0, -p.wheel_radius_m] + hub
        contact1 = _rotation(t1[3:]) @ [0, 0, -p.wheel_radius_m] + hub
        assert contact0[2] == pytest.approx(0.0, abs=1e-12)       # the wheel stands on the floor
        velocity = (contact1 - contact0) / 1e-6
        drive = np.array([rows[i][0], rows[i][1], 0.0])
        assert velocity == pytest.approx(-p.wheel_radius_m * drive, abs=1e-6)
        # Its hub lies where the row's rotation term says: L * (drive x z) points at the centre.
        assert np.cross(hub - [0, 0, p.wheel_radius_m], drive)[2] == pytest.approx(p.wheel_base_m)


def test_quaternions_are_unit_and_planar_transform_round_trips():
    for link in description.sensor_links():
        assert np.linalg.norm(link.transform[3:]) == pytest.approx(1.0)
    t = description.planar_transform(1.0, -2.0, 2.5)
    assert 2 * math.atan2(t[5], t[6]) == pytest.approx(2.5)
    assert description.quaternion_from_rpy(0, 0, 1.0) == pytest.approx(
        (0, 0, math.sin(0.5), math.cos(0.5)))
