"""The fused pose source in the offline tracker, and `omnifleet track --localization`."""
import json

import pytest

from omnifleet_core.estimation.sim_source import FusedPoseSource, WheelCalibration
from omnifleet_core.geometry import Pose2D
from omnifleet_core.tracking import run_tracking

ROW_OF_CODES = [Pose2D(0.25, 0.25, 0.0), Pose2D(3.25, 0.25, 0.0)]


def test_fused_source_keeps_ground_truth_on_the_path_where_odometry_drifts():
    fused = run_tracking(ROW_OF_CODES, 'tracker', 'realistic', seed=2, pose_source=FusedPoseSource())
    odom = run_tracking(ROW_OF_CODES, 'tracker', 'realistic', seed=2)
    assert fused.reached and odom.reached
    assert fused.metrics.max_deviation_m < 0.005
    assert odom.metrics.max_deviation_m > 2 * fused.metrics.max_deviation_m
    # Sample times count from the end of the standstill; the followed estimate is what `odom` holds.
    assert fused.samples[0].t_s == 0.0
    rec = fused.to_json_dict()
    assert rec['odom'][-1][1:] == [fused.samples[-1].estimate.x, fused.samples[-1].estimate.y,
                                   fused.samples[-1].estimate.theta]
    assert fused.samples[-1].estimate != fused.samples[-1].odom
    assert fused.samples[-1].estimate.distance_to(fused.samples[-1].truth) < 0.003


def test_calibration_file_is_read_and_checked(tmp_path):
    good = tmp_path / 'cal.yaml'
    good.write_text('radius_scale: [1.001, 0.999, 1.0]\nradius_scale_sigma: [1e-4, 1e-4, 1e-4]\n')
    cal = WheelCalibration.load(good)
    assert cal.radius_scale == (1.001, 0.999, 1.0)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('radius_scale: [1.0, 1.0]\nradius_scale_sigma: [1e-4, 1e-4, 1e-4]\n')
    with pytest.raises(ValueError, match='radius_scale'):
        WheelCalibration.load(bad)


def test_track_cli_localization_flag(tmp_path):
    cli = pytest.importorskip('omnifleet_ros.cli')
    wp = tmp_path / 'leg.yaml'
    wp.write_text('waypoints:\n  - {x: 0.25, y: 0.25, theta: 0}\n  - {x: 1.25, y: 0.25, theta: 0}\n')
    recs = {}
    for mode in ('odom', 'fused'):
        out = tmp_path / f'{mode}.json'
        assert cli.main(['track', '--waypoints', str(wp), '--seed', '3', '--localization', mode,
                         '--json', str(out)]) == 0
        recs[mode] = json.loads(out.read_text())
    assert set(recs['odom']) == set(recs['fused'])
    assert recs['fused']['max_deviation_m'] < recs['odom']['max_deviation_m']
    assert cli.main(['track', '--waypoints', str(wp), '--localization', 'odom',
                     '--calibration', str(wp)]) == 2


def test_track_cli_offset_moves_the_path_onto_the_codes(tmp_path, capsys):
    cli = pytest.importorskip('omnifleet_ros.cli')
    wp = tmp_path / 'border.yaml'          # along a cell border: 25 cm from every code
    wp.write_text('waypoints:\n  - {x: 0.0, y: 0.0, theta: 0}\n  - {x: 1.0, y: 0.0, theta: 0}\n')
    recs = {}
    for offset in ('0', '0.25'):
        out = tmp_path / f'{offset}.json'
        assert cli.main(['track', '--waypoints', str(wp), '--offset', offset, offset, '--seed', '1',
                         '--json', str(out)]) == 0
        recs[offset] = (json.loads(out.read_text()), capsys.readouterr().out)
    assert 'codes within view of the path: 0; sightings used: 0' in recs['0'][1]
    assert 'codes within view of the path: 3;' in recs['0.25'][1]
    assert recs['0.25'][0]['waypoints'][0][:2] == [0.25, 0.25]
    assert recs['0.25'][0]['truth'][0][1] == pytest.approx(0.25, abs=0.002)
    assert cli.main(['track', '--waypoints', str(wp), '--offset', '1', 'nan']) == 2


def test_calibrate_cli_saves_radii_and_bias_for_track(tmp_path, capsys):
    cli = pytest.importorskip('omnifleet_ros.cli')
    out = tmp_path / 'cal.yaml'
    assert cli.main(['calibrate', '--seed', '7', '--repeats', '1', '--out', str(out)]) == 0
    assert 'gyro bias' in capsys.readouterr().out
    import yaml
    rec = yaml.safe_load(out.read_text())
    truth = rec['simulator_truth']
    for est, true in zip(rec['wheel_radius_m'], truth['wheel_radius_m']):
        assert est == pytest.approx(true, rel=1e-3)
    assert abs(rec['gyro_bias_rad_s'] - truth['gyro_bias_rad_s']) < 4 * rec['gyro_bias_sigma_rad_s']
    cal = WheelCalibration.load(out)
    assert cal.radius_scale == tuple(rec['radius_scale'])
    out_json = tmp_path / 'cal.json'
    assert cli.main(['calibrate', '--seed', '7', '--repeats', '0', '--out', str(out_json)]) == 2
