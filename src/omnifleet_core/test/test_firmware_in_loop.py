"""The firmware's own C runs behind the simulated serial link: a host build of firmware/src/logic/ with
a different command-watchdog bound (compiled with -DCMD_WATCHDOG_TIMEOUT_MS=300) changes when the
simulated wheels brake after the link goes quiet; the shipped build brakes them 100 ms after the last
valid command. Measured on the plant's wheel speeds (ground truth), through the pty and the host link
as the bridge's serial driver runs it."""
from __future__ import annotations

import math
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from omnifleet_core.kinematics import inverse_kinematics
from omnifleet_core.protocol.host_link import HostLink, HostLinkConfig, LinkState
from omnifleet_core.protocol.serial_link import LinkDriver, SerialTransport
from omnifleet_core.sim import firmware_logic
from omnifleet_core.sim.mcu import LinkFaults, SimulatedMcu

FIRMWARE = Path(__file__).resolve().parents[3] / 'firmware'
TWIST = (0.15, 0.05, 0.4)


@pytest.fixture(scope='module')
def wd300_library(tmp_path_factory) -> Path:
    build = tmp_path_factory.mktemp('wd300')
    out = subprocess.run(['make', '-s', '-C', str(FIRMWARE), 'host-lib', f'BUILD={build}',
                          'DEFINES=-DCMD_WATCHDOG_TIMEOUT_MS=300u'], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    return build / 'host' / 'libomnifleet_logic.so'


def brake_delay_s(tmp_path: Path, library: Path | None) -> tuple[float, int]:
    """Drive, let the link go quiet, and return the time from the last COMMAND the firmware accepted
    to the brake's onset on the simulated wheel speed [s] (MCU clock), and the build's bound [ms]."""
    tmp_path.mkdir()
    mcu = SimulatedMcu(faults=LinkFaults(), seed=11, link_path=str(tmp_path / 'mcu.tty'), firmware=library)
    trace: list[tuple[np.ndarray, np.ndarray]] = []     # (times [s], wheel angles (k, 3) [rad])
    mcu.plant.fleet.substep_listeners.append(lambda tr: trace.append((tr.t_s, tr.wheel_angle_rad[:, 0, :])))
    # The host asks for a 1 s watchdog: the firmware's build bound decides.
    driver = LinkDriver(SerialTransport(mcu.port, reopen_period_s=0.2),
                        HostLink(HostLinkConfig(command_timeout_ms=1000)))
    wheels = inverse_kinematics(*TWIST)
    with mcu:
        driver.start()
        try:
            deadline = time.monotonic() + 30          # the handshake, on a loaded machine
            while driver.link.state is not LinkState.OK and time.monotonic() < deadline:
                time.sleep(0.02)
            assert driver.link.state is LinkState.OK, driver.link.stats
            end = time.monotonic() + 1.0
            while time.monotonic() < end or len(mcu.applied) < 30:
                driver.set_wheel_speeds(wheels)
                time.sleep(0.02)
            mcu.outage(60.0)
            deadline = time.monotonic() + 60
            # Until the MCU clock (behind real time on a loaded machine) is 0.8 s past the last command.
            while mcu.mcu_time_us < mcu.applied_us[-1] + 800_000 and time.monotonic() < deadline:
                driver.set_wheel_speeds(wheels)      # sent, never arrives
                time.sleep(0.02)
        finally:
            driver.stop()
    with mcu.lock:
        # The last command the firmware accepted (the outage drops all later ones); no reboot: the MCU
        # clock is the plant's clock.
        last_cmd_s = mcu.applied_us[-1] * 1e-6
        bound_ms = mcu.board.watchdog_bound_ms
    t = np.concatenate([a for a, _ in trace])
    angle = np.concatenate([b for _, b in trace])
    speed = np.diff(angle, axis=0) / np.diff(t)[:, None]            # mean speed over each 1 ms sub-step
    t_mid = t[1:]
    k = int(np.argmax(np.abs(wheels)))                             # the fastest wheel
    steady = (t_mid > last_cmd_s - 0.03) & (t_mid <= last_cmd_s)    # (a loaded host may pause earlier)
    running = float(np.mean(speed[steady, k]))
    assert abs(running) > 3.0, f'wheel {k + 1} ran at {running:.2f} rad/s before the link went quiet'
    assert np.max(np.abs(speed[steady, k] - running)) < 0.1 * abs(running), 'the PID did not hold the speed'
    # The brake's onset: the first sub-step after the last command where the wheel runs 5 % below its
    # speed, never to come back (the motor's lag then runs it down).
    after = t_mid > last_cmd_s
    slow = np.abs(speed[:, k]) < 0.95 * abs(running)
    onset = next(i for i in np.flatnonzero(after & slow) if slow[i:].all())
    assert abs(speed[-1, k]) < 0.05 * abs(running), 'the wheel did not stop'
    return float(t_mid[onset] - last_cmd_s), bound_ms


@pytest.mark.timeout(120)
def test_the_watchdog_of_the_firmware_build_stops_the_wheels(tmp_path, wd300_library):
    shipped, shipped_bound = brake_delay_s(tmp_path / 'shipped', None)
    changed, changed_bound = brake_delay_s(tmp_path / 'wd300', wd300_library)
    assert (shipped_bound, changed_bound) == (100, 300)
    # The brake comes at the first 1 kHz poll at or after the timeout; the wheel is 5 % below its speed
    # about 3.6 ms later (the motor's 70 ms lag), sooner if it ran a little below its mean then.
    lag = -0.070 * math.log(0.95)
    assert 0.100 - 0.001 <= shipped <= 0.100 + 0.001 + lag + 0.003, shipped
    assert 0.300 - 0.001 <= changed <= 0.300 + 0.001 + lag + 0.003, changed
    print(f'brake onset after the last command: shipped build {shipped * 1e3:.1f} ms, '
          f'CMD_WATCHDOG_TIMEOUT_MS=300 build {changed * 1e3:.1f} ms')


def test_a_missing_library_says_how_to_build_it(tmp_path):
    with pytest.raises(firmware_logic.FirmwareLibraryMissing, match='make -C .*firmware host-lib'):
        SimulatedMcu(firmware=tmp_path / 'nowhere.so')
