"""The load of bench/fleet_scaling.py drives every robot without touching anything: each robot's
waypoints keep its footprint on free floor, away from the map's edge and from every other robot's
reach, whatever the robots' relative timing. (The old load, 2 m along +y, drove most robots of a
50-robot fleet into the racks: the bridges then spent their time in contact handling and the poses
went stale.) Checked here independently of the script's own check: points on each footprint's rim
against the map's blocked cells, and the swept footprints pairwise."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))

import fleet_scaling  # noqa: E402
from omnifleet_core.fleet import default_scenario  # noqa: E402
from omnifleet_core.geometry import Pose2D  # noqa: E402
from omnifleet_core.robot import DEFAULT_ROBOT  # noqa: E402

R = DEFAULT_ROBOT.footprint_radius_m


def _segment_distance(a0, a1, b0, b1) -> float:
    """Smallest distance between two 2-D segments (sampled finely: the load's are centimetres)."""
    t = np.linspace(0.0, 1.0, 41)[:, None]
    pa = a0 + t * (a1 - a0)
    pb = b0 + t * (b1 - b0)
    return float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)))


@pytest.mark.parametrize('n', [6, 50, 100])
def test_the_load_keeps_every_footprint_on_free_floor_and_apart(n):
    scenario = default_scenario(n)
    grid = scenario.grid
    starts = dict(scenario.robots, robot1=Pose2D(0.25, 0.75, 0.0))
    plan = fleet_scaling.load_waypoints(grid, starts, 27.0)
    assert sorted(plan) == sorted(starts)
    width, height = grid.width * grid.cell_size_m, grid.height * grid.cell_size_m
    angles = np.linspace(0.0, 2 * math.pi, 72, endpoint=False)
    rim = R * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    segments = {}
    for name, waypoints in plan.items():
        # Long enough to outlast the settling time and the window (legs of LOAD_LEG_S each).
        assert len(waypoints) * fleet_scaling.LOAD_LEG_S >= 27.0
        start = starts[name]
        path = [start] + waypoints
        xs, ys = [p.x for p in path], [p.y for p in path]
        assert max(abs(p.y - start.y) for p in path) == 0.0          # along the aisle
        assert max(math.hypot(p.x - start.x, p.y - start.y) for p in path) > 0.03   # it drives
        for a, b in set(zip(path, path[1:])):                         # swept, every 5 mm
            steps = max(1, math.ceil(math.hypot(b.x - a.x, b.y - a.y) / 0.005))
            t = np.linspace(0.0, 1.0, steps + 1)[:, None]
            x = (a.x + (b.x - a.x) * t + rim[:, 0]).ravel()
            y = (a.y + (b.y - a.y) * t + rim[:, 1]).ravel()
            inside = (x > 0.0) & (x < width) & (y > 0.0) & (y < height)
            assert inside.all(), (name, a, b)
            cols, rows = (x // grid.cell_size_m).astype(int), (y // grid.cell_size_m).astype(int)
            hit = grid.blocked[rows, cols]
            assert not hit.any(), (name, a, b, (cols[hit.argmax()], rows[hit.argmax()]))
        segments[name] = (np.array([min(xs), start.y]), np.array([max(xs), start.y]))
    names = list(segments)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            a0, a1 = segments[a]
            b0, b1 = segments[b]
            if np.linalg.norm((a0 + a1) / 2 - (b0 + b1) / 2) > 1.0:
                continue                                              # far apart anyway
            assert _segment_distance(a0, a1, b0, b1) > 2 * R, (a, b)


def test_a_load_that_would_touch_is_refused_with_the_reason():
    scenario = default_scenario(6)
    with pytest.raises(ValueError, match=r'robot1: footprint at \(0.45, 0.25\) m leaves its cell \(0, 0\)'):
        fleet_scaling.load_waypoints(scenario.grid, scenario.robots, 10.0, amplitude_m=0.2)
    with pytest.raises(ValueError, match=r'robot1: start \(0.75, 0.75\) m is in a blocked cell'):
        fleet_scaling.load_waypoints(scenario.grid, dict(scenario.robots, robot1=Pose2D(0.75, 0.75)),
                                     10.0)
