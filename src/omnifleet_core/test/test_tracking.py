"""The offline tracking loop, its metrics, the paths and YAML waypoint files."""
import json
import math

import numpy as np
import pytest

from omnifleet_core.geometry import Pose2D
from omnifleet_core.paths import (circle_path, hexagram_path, load_waypoints, named_path,
                                  square_path, straight_path, waypoints_from_data)
from omnifleet_core.tracking import (OdometryPoseSource, TrackingSample, compute_metrics,
                                     cross_track_errors, run_tracking)

JSON_FIELDS = {'path', 'controller', 'noise', 'seed', 'reached', 'duration_s', 'max_deviation_m',
               'rmse_m', 'odom_max_deviation_m', 'odom_rmse_m', 'final_position_error_m',
               'final_heading_error_rad', 'waypoints', 'truth', 'odom', 'wheel_speeds'}
SHORT = [Pose2D(0, 0, 0), Pose2D(0.4, 0.0, 0.0), Pose2D(0.4, 0.3, 0.5)]


def test_report_paths_in_metres_and_radians():
    s = straight_path()
    assert (s[0], s[-1]) == (Pose2D(0, 0, 0), Pose2D(10.0, 10.0, math.pi / 4))
    assert [(p.x, p.y) for p in square_path()] == [(0, 0), (0, 2), (2, 2), (2, 0), (0, 0)]
    h = hexagram_path()
    assert len(h) == 13 and h[0] == h[-1] == Pose2D(6.0, 2.0, 0.0)
    c = circle_path()
    assert len(c) == 127 and c[0].x == pytest.approx(6.0) and c[-1].y == pytest.approx(4.0)
    assert all(math.hypot(p.x - 4, p.y - 4) == pytest.approx(2.0) for p in c)
    assert c[1].y > 4.0                                    # counter-clockwise


def test_cross_track_uses_previous_and_current_target():
    wps = [Pose2D(0, 0), Pose2D(1, 0), Pose2D(1, 1)]
    poses = [Pose2D(0.5, 0.02), Pose2D(0.5, 0.02), Pose2D(1.03, 0.5)]
    e = cross_track_errors(poses, [0, 1, 1], wps)
    np.testing.assert_allclose(e, [0.02, 0.5, 0.03])


def test_rmse_is_over_all_samples():
    wps = [Pose2D(0, 0), Pose2D(1, 0)]
    samples = [TrackingSample(0.05 * k, Pose2D(0.1 * k, y), Pose2D(), Pose2D(0.1 * k, 2 * y), 0,
                              (0, 0, 0), (0, 0, 0)) for k, y in enumerate([0.0, 0.01, 0.02, 0.0])]
    m = compute_metrics(samples, wps)
    assert m.max_deviation_m == pytest.approx(0.02)
    assert m.rmse_m == pytest.approx(math.sqrt((0.01 ** 2 + 0.02 ** 2) / 4))
    assert m.odom_max_deviation_m == pytest.approx(0.04)


def test_json_record_has_exactly_the_issue_fields():
    run = run_tracking(SHORT, 'tracker', 'realistic', seed=3, path_name='short')
    rec = json.loads(json.dumps(run.to_json_dict()))
    assert set(rec) == JSON_FIELDS
    assert rec['reached'] is True and rec['seed'] == 3 and rec['noise'] == 'realistic'
    assert rec['waypoints'] == [[p.x, p.y, p.theta] for p in SHORT]
    n = len(rec['truth'])
    assert n == len(rec['odom']) == len(rec['wheel_speeds']) > 10
    assert all(len(r) == 4 for r in rec['truth'] + rec['odom'] + rec['wheel_speeds'])
    t = np.array([r[0] for r in rec['odom']])
    np.testing.assert_allclose(np.diff(t), 0.05, atol=1e-9)
    assert rec['duration_s'] == pytest.approx(t[-1])
    assert rec['odom_max_deviation_m'] >= rec['odom_rmse_m'] > 0


def test_wheel_speeds_are_measured_from_encoders():
    run = run_tracking([Pose2D(), Pose2D(1.0, 0.0)], 'tracker', 'ideal')
    cruise = [s for s in run.samples if 2.0 < s.t_s < 4.0]
    # Straight ahead along body x at 0.2 m/s: wheel 1 at v / r, wheels 2 and 3 at -v / (2 r).
    w = np.mean([s.wheel_speeds_rad_s for s in cruise], axis=0)
    np.testing.assert_allclose(w, [0.2 / 0.029, -0.1 / 0.029, -0.1 / 0.029], rtol=2e-3)


def test_pose_source_seam_replaces_odometry():
    class Offset(OdometryPoseSource):
        """Odometry shifted by 5 cm in y: the controller must follow the estimate, not odometry."""
        name = 'offset'
        calls = 0

        def update(self, plant, dt_s):
            Offset.calls += 1
            p = super().update(plant, dt_s)
            return Pose2D(p.x, p.y + 0.05, p.theta)

    run = run_tracking([Pose2D(), Pose2D(1.0, 0.0)], 'tracker', 'ideal', pose_source=Offset())
    assert run.reached and Offset.calls == len(run.samples)
    assert run.samples[-1].truth.y == pytest.approx(-0.05, abs=2e-3)     # steered by the estimate
    assert run.samples[-1].estimate.y == pytest.approx(0.0, abs=2e-3)


def test_yaml_waypoints(tmp_path):
    f = tmp_path / 'wps.yaml'
    f.write_text('waypoints:\n  - {x: 0, y: 0, theta: 0}\n  - {x: 1.5, y: -2, theta: 0.5}\n')
    assert load_waypoints(f) == [Pose2D(0, 0, 0), Pose2D(1.5, -2.0, 0.5)]


@pytest.mark.parametrize('data,message', [
    ({'points': []}, 'waypoints'),
    ({'waypoints': [{'x': 0, 'y': 0}]}, 'at least 2'),
    ({'waypoints': [{'x': 0, 'y': 0}, {'x': 'a', 'y': 0}]}, r'waypoints\[1\]\.x'),
    ({'waypoints': [{'x': 0, 'y': 0}, {'x': 1, 'y': float('nan')}]}, r'waypoints\[1\]\.y'),
    ({'waypoints': [{'x': 0, 'y': 0}, {'x': 1, 'y': 0, 'z': 1}]}, 'unknown keys'),
])
def test_bad_waypoint_data_names_the_problem(data, message):
    with pytest.raises(ValueError, match=message):
        waypoints_from_data(data)


def test_unknown_path_name_lists_known_ones():
    with pytest.raises(ValueError, match='square'):
        named_path('triangle')
