"""`omnifleet link-check` against the simulated STM32 on a pty (no ROS involved)."""
from __future__ import annotations

from omnifleet_core.sim.mcu import LinkFaults, SimulatedMcu
from omnifleet_ros.cli import main


def test_clean_link_drives_one_wheel(tmp_path, capsys):
    with SimulatedMcu(seed=4, link_path=str(tmp_path / 'tty')) as mcu:
        code = main(['link-check', mcu.port, '--seconds', '1', '--wheel', '2', '--speed', '3.0'])
    out = capsys.readouterr().out
    assert code == 0, out
    assert 'firmware 1.0' in out and 'device 0x51000004' in out
    lines = {line.split(':')[0]: line for line in out.splitlines()}
    # Wheel 2 turned at about 3 rad/s = 1891 counts/s; the others stood still.
    rate = float(lines['wheel2'].split('(')[1].split(' counts')[0].split(', ')[1])
    assert abs(rate - 3.0 * 3960 / 6.283185) < 150, lines['wheel2']
    assert '+0 during the check' in lines['wheel1'] and '+0 during the check' in lines['wheel3']


def test_corrupted_link_is_reported(tmp_path, capsys):
    with SimulatedMcu(faults=LinkFaults(corrupt=0.2), seed=5, link_path=str(tmp_path / 'tty')) as mcu:
        code = main(['link-check', mcu.port, '--seconds', '1'])
    out = capsys.readouterr().out
    assert code == 3, out
    assert 'bad frames: host saw' in out and 'host saw 0 ' not in out


def test_missing_port(tmp_path, capsys):
    assert main(['link-check', str(tmp_path / 'nothing')]) == 1
    assert 'no handshake' in capsys.readouterr().err
