"""PNG pictures of single- and multi-robot plans, like the seed report's Fig. 5.21-5.23.

Grid with obstacles in dark grey, one colour per robot, a circle at each start and a star at each
goal; along each path the line darkens with time (light at t=0, full colour at the arrival) and cells
where the robot waits get a dot whose size grows with the waiting time. matplotlib is imported only
when a figure is drawn, with the non-interactive Agg backend.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .grid import Cell, Grid


def plot_plan(grid: Grid, paths: list[list[Cell]], out_png: str | Path, starts: list[Cell] | None = None,
              goals: list[Cell] | None = None, title: str | None = None, dpi: int = 120) -> Path:
    """Draw ``paths`` (cells per timestep) on ``grid`` into ``out_png``; returns the file path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    starts = starts if starts is not None else [p[0] for p in paths]
    goals = goals if goals is not None else [p[-1] for p in paths]
    h, w = grid.height, grid.width
    scale = min(12.0 / max(w, 1), 9.0 / max(h, 1))
    fig, ax = plt.subplots(figsize=(max(4.0, w * scale + 1.5), max(3.0, h * scale + 1.0)))
    ax.imshow(np.where(grid.blocked, 0.25, 1.0), cmap='gray', vmin=0, vmax=1, origin='upper',
              extent=(-0.5, w - 0.5, h - 0.5, -0.5), interpolation='nearest')
    if w <= 64 and h <= 64:
        ax.set_xticks(np.arange(-0.5, w, 1), minor=True)
        ax.set_yticks(np.arange(-0.5, h, 1), minor=True)
        ax.grid(which='minor', color='0.85', linewidth=0.4)
        ax.tick_params(which='minor', length=0)
    cmap = plt.get_cmap('tab10' if len(paths) <= 10 else 'turbo')
    marker = max(2.0, min(9.0, 300.0 / max(w, h)))
    for i, path in enumerate(paths):
        colour = cmap(i % 10) if len(paths) <= 10 else cmap(i / max(1, len(paths) - 1))
        pts = np.array(path, dtype=float)
        if len(pts) >= 2:
            segments = np.stack([pts[:-1], pts[1:]], axis=1)
            alpha = np.linspace(0.25, 1.0, len(segments))
            rgba = np.tile(np.array(colour), (len(segments), 1))
            rgba[:, 3] = alpha
            ax.add_collection(LineCollection(segments, colors=rgba, linewidths=max(1.0, marker / 3)))
        waits: dict[Cell, int] = {}
        for a, b in zip(path, path[1:]):
            if a == b:
                waits[tuple(a)] = waits.get(tuple(a), 0) + 1
        for (x, y), n in waits.items():
            ax.plot(x, y, 'o', color=colour, markersize=marker * 0.4 * (1 + np.log1p(n)), alpha=0.6)
        sx, sy = starts[i]
        gx, gy = goals[i]
        ax.plot(sx, sy, 'o', color=colour, markersize=marker, markeredgecolor='k', markeredgewidth=0.5)
        ax.plot(gx, gy, '*', color=colour, markersize=marker * 1.4, markeredgecolor='k', markeredgewidth=0.5)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect('equal')
    ax.set_xlabel('x (column)')
    ax.set_ylabel('y (row)')
    ax.set_title(title or f'{len(paths)} robot plan on {grid.name} (o start, * goal; darker = later)')
    fig.tight_layout()
    out = Path(out_png)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out
