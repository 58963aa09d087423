"""Drive identification: the wheel drive the host sees, open loop (simulator) and through the
firmware's PID (the C-backed simulated MCU behind a pseudo-terminal).

The same step excitation (omnifleet_core.control.drive_identification.step_excitation: steps of 3-80 %
of the no-load speed, 20 Hz commands like the navigate server) is sent
  * to the open-loop plant in simulated time: the fit must find the noise profile's own lag and dead
    zone (the method checked against a known answer);
  * through HostLink / LinkDriver over a pty to SimulatedMcu, which runs firmware/src/logic's PID at
    100 Hz on the same plant, in real time: what a host sees of a real robot's closed loop, on the
    MCU's clock (the link's own delay is bench/serial_link.py's figure).
The wheel angles are the host's own (odometry updates, resampled at the command times). The closed
loop's figures are what RobotParams.drive_lag_s / drive_dead_zone give the host's tracker on hardware.

    python3 bench/drive_identification.py            # about 2 min; writes section drive_identification
    python3 bench/drive_identification.py --quick    # one seed, no RESULTS.md update
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

from _results import write_section  # noqa: E402

from omnifleet_core.control.drive_identification import (identify_drive, resample_increments,  # noqa: E402
                                                         step_excitation)
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.protocol.host_link import HostLink  # noqa: E402
from omnifleet_core.protocol.serial_link import LinkDriver, SerialTransport  # noqa: E402
from omnifleet_core.robot import DEFAULT_ROBOT  # noqa: E402
from omnifleet_core.sim.mcu import SimulatedMcu  # noqa: E402
from omnifleet_core.sim.noise import load_noise_profile  # noqa: E402
from omnifleet_core.sim.plant import Plant  # noqa: E402

PERIOD_S = 0.05
W0 = DEFAULT_ROBOT.no_load_speed_rad_s


def open_loop(profile: str, seed: int):
    """The excitation on the plant in simulated time; angles from its encoder counts."""
    plant = Plant(Pose2D(), profile, seed=seed)
    commands = step_excitation(W0, PERIOD_S)
    times, angles = [0.0], [np.zeros(3)]
    for k, command in enumerate(commands):
        plant.command(command)
        plant.step(PERIOD_S)
        times.append((k + 1) * PERIOD_S)
        angles.append(np.asarray(plant.encoder_counts(), dtype=float) * 2 * np.pi / DEFAULT_ROBOT.counts_per_rev)
    command_times = [k * PERIOD_S for k in range(len(commands) + 1)]
    return commands + [(0.0, 0.0, 0.0)], command_times, resample_increments(command_times, times, angles)


def closed_loop(profile: str, seed: int, workdir: str):
    """The excitation through the serial link to the C-backed simulated MCU, in real time, judged on
    the MCU's clock: each command from when the board applied it (the simulated MCU's record), the
    wheel angles from the host's odometry at the STATE frames' MCU times. (A loaded machine delays
    the host's commands and the simulation thread; on the MCU's clock the response is still exact.)"""
    mcu = SimulatedMcu(plant=Plant(Pose2D(), profile, seed=seed), seed=seed,
                       link_path=os.path.join(workdir, f'{profile}-{seed}.tty'))
    lock = threading.Lock()
    times, angles = [], []

    def on_update(update):
        with lock:
            times.append(update.state.mcu_time_us * 1e-6)
            angles.append(update.wheel_angles_rad)
    link = HostLink()
    driver = LinkDriver(SerialTransport(mcu.port, reopen_period_s=0.2), link, on_update=on_update)
    mcu.start()
    driver.start()
    try:
        deadline = time.monotonic() + 10
        while not times and time.monotonic() < deadline:
            time.sleep(0.05)
        if not times:
            raise RuntimeError('closed_loop: no STATE frame from the simulated MCU within 10 s')
        next_at = time.monotonic()
        for command in step_excitation(W0, PERIOD_S) + [(0.0, 0.0, 0.0)] * 10:
            driver.set_wheel_speeds(command)
            next_at += PERIOD_S
            time.sleep(max(0.0, next_at - time.monotonic()))
        time.sleep(0.1)                      # the last interval's measurements
    finally:
        driver.stop()
        mcu.stop()
    counts_per_rad = link.config.counts_per_rad
    commands = [tuple(v / counts_per_rad for v in c.targets_counts_s) for c in mcu.applied]
    command_times = [t * 1e-6 for t in mcu.applied_us]
    with lock:
        increments = resample_increments(command_times, list(times), list(angles))
    return commands, command_times, increments


def fit(record, nominal_tau_s: float, nominal_dead_zone: float):
    commands, command_times, increments = record
    return identify_drive(commands, command_times, increments, W0, nominal_tau_s, nominal_dead_zone)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=3)
    parser.add_argument('--quick', action='store_true', help='one seed; do not write bench/RESULTS.md')
    args = parser.parse_args(argv)
    seeds = range(1 if args.quick else args.seeds)
    started = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    load_before = os.getloadavg()[0]
    rows = []
    closed = {}
    with tempfile.TemporaryDirectory() as workdir:
        for profile in ('realistic', 'ideal_motor'):
            p = load_noise_profile(profile)
            for path, run in (('open loop (plant, simulated time)', lambda s: open_loop(profile, s)),
                              ('firmware PID over the serial link (real time)',
                               lambda s: closed_loop(profile, s, workdir))):
                fits = [fit(run(s), p.motor_time_constant_s, p.pwm_dead_zone) for s in seeds]
                for s, f in zip(seeds, fits):
                    print(f'{profile:12s} {path:45s} seed {s}: tau {f.tau_s * 1000:.0f} ms, dead zone '
                          f'{f.dead_zone:.4f}, rms {f.rms_residual_rad * 1000:.1f} mrad '
                          f'(profile model {f.nominal_rms_residual_rad * 1000:.1f}), n {f.samples}', flush=True)
                if path.startswith('firmware'):
                    closed[profile] = fits
                rows.append((profile, p, path, fits))
    lines = [
        '## drive_identification: the wheel drive the host sees',
        '',
        f'`python3 bench/drive_identification.py` ({len(seeds)} seeds per row; {started}, load average '
        f'{load_before:.1f} before). The same step excitation (3-80 % of the no-load speed, 20 Hz '
        'commands) on each path; the fit is the least-squares (lag, dead zone) of the tracker\'s model '
        'bank (0-200 ms by 5 ms, 0-0.2 by 0.0125) over the whole record; residuals are per command interval '
        '(50 ms open loop, 20 ms on the serial link: the link repeats each command at 50 Hz) and wheel. '
        'Open loop, the fit must find the noise profile\'s own figures; through the firmware\'s '
        'PID the host sees a lag and no dead zone (timed on the MCU\'s clock: commands from when the board '
        'applied them, angles at the STATE frames\' times).',
        '',
        '| plant profile (lag, dead zone) | path | lag [ms] per seed | dead zone per seed | '
        'rms residual [mrad] best / profile model |',
        '|---|---|---|---|---|',
    ]
    for profile, p, path, fits in rows:
        lines.append(
            f'| {profile} ({p.motor_time_constant_s * 1000:.0f} ms, {p.pwm_dead_zone:.2f}) | {path} | '
            + ', '.join(f'{f.tau_s * 1000:.0f}' for f in fits) + ' | '
            + ', '.join(f'{f.dead_zone:.4f}' for f in fits) + ' | '
            + f'{statistics.mean(f.rms_residual_rad for f in fits) * 1000:.1f} / '
            + f'{statistics.mean(f.nominal_rms_residual_rad for f in fits) * 1000:.1f} |')
    real = closed['realistic']
    lines += ['',
              f'The host\'s nominal drive for a robot with the firmware\'s PID (RobotParams.drive_lag_s, '
              f'drive_dead_zone: what `--sim-serial` gives the navigate server, and a real robot\'s, README) is the '
              f'closed loop on the realistic motor: lag {statistics.median(f.tau_s for f in real) * 1000:.0f} ms '
              f'(median of the seeds), dead zone {statistics.median(f.dead_zone for f in real):.4f}.']
    text = '\n'.join(lines)
    print(text)
    if not args.quick:
        write_section('drive_identification', text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
