"""The report's figures (Fig. 5.5 to 5.20) for one tracking run, drawn from its JSON record.

``plot_run(record, out_dir)`` takes the dictionary that ``omnifleet track --json`` writes (so recorded
runs can be re-plotted) and writes four PNG files: the trajectory against the ideal path with heading
arrows, the heading (pose) error against time, theta against time, and the wheel speed profiles.
matplotlib is imported here, lazily, with the Agg backend (no display needed).
"""
from __future__ import annotations

import math
from pathlib import Path

from omnifleet_core.control.base import signed_cross_track
from omnifleet_core.geometry import Pose2D, wrap_angle


def target_indices(poses: list[Pose2D], waypoints: list[Pose2D]) -> list[int]:
    """For each pose, the index (into ``waypoints``) of the target it was heading for: walking
    forward, the next segment becomes current when the pose is nearer to it than to the current one."""
    seg = 0
    out = []
    for p in poses:
        while seg + 2 < len(waypoints) and (
                abs(signed_cross_track(p, waypoints[seg + 1], waypoints[seg + 2]))
                <= abs(signed_cross_track(p, waypoints[seg], waypoints[seg + 1]))):
            seg += 1
        out.append(seg + 1)
    return out


def plot_run(record: dict, out_dir: str | Path, prefix: str | None = None) -> list[Path]:
    """Write the four figures of ``record`` into ``out_dir``; returns the files written."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = prefix or f"{record['path']}_{record['controller']}_{record['noise']}_s{record['seed']}"
    title = (f"{record['path']}: {record['controller']} controller, noise {record['noise']}, "
             f"seed {record['seed']}")
    wps = [Pose2D(*w) for w in record['waypoints']]
    odom = record['odom']
    truth = record['truth']
    files = []

    fig, ax = plt.subplots(figsize=(7, 7))
    ax.plot([w.x for w in wps], [w.y for w in wps], 'b--', lw=1, label='ideal path')
    ax.plot([r[1] for r in odom], [r[2] for r in odom], 'r-', lw=1.2, label='odometry')
    ax.plot([r[1] for r in truth], [r[2] for r in truth], color='0.5', lw=0.8,
            label='ground truth')
    span = max(max(w.x for w in wps) - min(w.x for w in wps),
               max(w.y for w in wps) - min(w.y for w in wps), 0.5)
    step = max(1, len(odom) // 40)
    arrow = 0.04 * span
    for r in odom[::step]:
        ax.arrow(r[1], r[2], arrow * math.cos(r[3]), arrow * math.sin(r[3]), head_width=arrow * 0.3,
                 color='r', alpha=0.6, length_includes_head=True)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f"{title}\nmax deviation {record['odom_max_deviation_m'] * 1000:.2f} mm "
                 f"(odometry), {record['max_deviation_m'] * 1000:.1f} mm (ground truth)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    files.append(_save(fig, out / f'{name}_trajectory.png', plt))

    poses = [Pose2D(r[1], r[2], r[3]) for r in odom]
    idx = target_indices(poses, wps)
    t = [r[0] for r in odom]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, [math.degrees(wrap_angle(wps[i].theta - p.theta)) for p, i in zip(poses, idx)], 'r-')
    ax.axhline(0.0, color='g', lw=0.8)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('theta_goal - theta [deg]')
    ax.set_title(f'Pose (heading) error, {title}', fontsize=9)
    ax.grid(alpha=0.3)
    files.append(_save(fig, out / f'{name}_heading_error.png', plt))

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, [math.degrees(r[3]) for r in odom], 'r-', label='theta (odometry)')
    ax.plot([r[0] for r in truth], [math.degrees(r[3]) for r in truth], color='0.5', lw=0.8,
            label='theta (ground truth)')
    ax.plot(t, [math.degrees(wps[i].theta) for i in idx], 'g--', lw=0.8, label='theta_goal')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('theta [deg]')
    ax.set_title(f'Theta response, {title}', fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    files.append(_save(fig, out / f'{name}_theta.png', plt))

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ws = record['wheel_speeds']
    for k in range(3):
        ax.plot([r[0] for r in ws], [r[k + 1] for r in ws], lw=0.9, label=f'wheel {k + 1}')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('wheel speed [rad/s]')
    ax.set_title(f'Angular wheel velocity profiles (from encoders), {title}', fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    files.append(_save(fig, out / f'{name}_wheel_speeds.png', plt))
    return files


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
