"""Fleet scenario files (YAML) and the default warehouse.

A scenario names a map (MovingAI ``.map`` or Nav2 ``.yaml``; a relative path is relative to the
scenario file), the cell size [m] for MovingAI maps, and the robots with their start poses (map
frame [m, rad]; odometry and the simulator's ground truth both begin there)::

    map: warehouse.map
    cell_size_m: 0.5
    robots:
      - {name: robot1, start: {x: 0.25, y: 0.25, theta: 0.0}}

The default warehouse (``maps/warehouse.map``, 25 x 13 cells of 0.5 m: aisles between rows of racks,
cross aisles every 2.5 m) holds up to 175 robots on its aisle cells; :func:`default_scenario` places
N robots on the top aisle from (0.25, 0.25) along +x, then the bottom aisle, then the middle ones.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from omnifleet_core.geometry import Pose2D
from omnifleet_core.planning import DEFAULT_CELL_SIZE_M, Grid, MapFormatError, load_map
from omnifleet_core.planning.grid import format_movingai_map
from omnifleet_core.validation import MAX_HEADING_RAD, check_number
from omnifleet_core.yaml_io import safe_load

from .agents import check_name

MAPS_DIR = Path(__file__).resolve().parent.parent / 'maps'
DEFAULT_MAP = MAPS_DIR / 'warehouse.map'
DEFAULT_START_ROWS = (0, 12, 6, 2, 10, 4, 8)
MAX_ROBOTS = 1000          # robots in one scenario
MAX_CELL_SIZE_M = 10.0


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file, the field and the problem."""


@dataclass
class FleetScenario:
    """A map and robots with start poses."""

    map_path: Path
    cell_size_m: float
    robots: dict[str, Pose2D]
    grid: Grid

    def robot_names(self) -> list[str]:
        return list(self.robots)


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f'{where}: expected a finite number, got {value!r}')
    return float(value)


def check_starts(grid: Grid, robots: dict[str, Pose2D], where: str = 'robots',
                 footprint_radius_m: float = 0.15) -> None:
    """Each start inside the map on a cell the robot fits in, no two robots in one cell."""
    fits = grid.inflated(footprint_radius_m)
    seen: dict[tuple[int, int], str] = {}
    for name, pose in robots.items():
        try:
            cell = grid.world_to_cell(pose.x, pose.y)
        except ValueError as exc:
            raise ScenarioError(f'{where}: {name}: start {exc}') from None
        if fits.blocked[cell[1], cell[0]]:
            raise ScenarioError(f'{where}: {name}: start ({pose.x}, {pose.y}) is in cell {cell}, '
                                f'which is blocked (or too narrow for the robot)')
        if cell in seen:
            raise ScenarioError(f'{where}: {name}: start cell {cell} is also {seen[cell]}\'s')
        seen[cell] = name


def load_fleet_scenario(path: str | Path) -> FleetScenario:
    """Read and check a scenario file (see the module docstring)."""
    path = Path(path)
    try:
        data = safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ScenarioError(f'{path}: cannot read the scenario: {exc}') from None
    if not isinstance(data, dict):
        raise ScenarioError(f'{path}: expected a mapping with map, cell_size_m, robots')
    unknown = set(data) - {'map', 'cell_size_m', 'robots'}
    if unknown:
        raise ScenarioError(f'{path}: unknown field(s) {sorted(unknown)}; known: map, cell_size_m, robots')
    if not isinstance(data.get('map'), str):
        raise ScenarioError(f'{path}: map: expected a map file name (.map or .yaml)')
    map_path = Path(data['map'])
    if not map_path.is_absolute():
        map_path = (path.parent / map_path).resolve()
    cell = _number(data.get('cell_size_m', DEFAULT_CELL_SIZE_M), f'{path}: cell_size_m')
    reason = check_number(cell, 'cell_size_m', 0.0, MAX_CELL_SIZE_M, 'm', low_open=True)
    if reason:
        raise ScenarioError(f'{path}: {reason}')
    try:
        grid = load_map(map_path, cell_size_m=cell)
    except (MapFormatError, OSError, ValueError) as exc:
        raise ScenarioError(f'{path}: map: {exc}') from None
    entries = data.get('robots')
    if not isinstance(entries, list) or not entries:
        raise ScenarioError(f'{path}: robots: expected a non-empty list of {{name, start}}')
    if len(entries) > MAX_ROBOTS:
        raise ScenarioError(f'{path}: robots: {len(entries)} robots is more than the limit of '
                            f'{MAX_ROBOTS}')
    robots: dict[str, Pose2D] = {}
    for i, entry in enumerate(entries):
        where = f'{path}: robots[{i}]'
        if not isinstance(entry, dict) or set(entry) - {'name', 'start'}:
            raise ScenarioError(f'{where}: expected {{name: ..., start: {{x, y, theta}}}}, got {entry!r}')
        try:
            name = check_name(entry.get('name'))
        except ValueError as exc:
            raise ScenarioError(f'{where}.name: {exc}') from None
        if name in robots:
            raise ScenarioError(f'{where}.name: {name!r} is listed twice')
        start = entry.get('start')
        if not isinstance(start, dict) or set(start) - {'x', 'y', 'theta'} or not {'x', 'y'} <= set(start):
            raise ScenarioError(f'{where}.start: expected {{x: m, y: m, theta: rad}}, got {start!r}')
        theta = _number(start.get('theta', 0.0), f'{where}.start.theta')
        reason = check_number(theta, f'{where}.start.theta', -MAX_HEADING_RAD, MAX_HEADING_RAD,
                              'rad', 'two turns either way')
        if reason:
            raise ScenarioError(reason)
        robots[name] = Pose2D(_number(start['x'], f'{where}.start.x'),
                              _number(start['y'], f'{where}.start.y'), theta)
    check_starts(grid, robots, f'{path}: robots')
    return FleetScenario(map_path, cell, robots, grid)


def default_start_cells(grid: Grid, count: int) -> list[tuple[int, int]]:
    """``count`` free cells of the default warehouse for robots to start in (see the module doc)."""
    cells = [(c, r) for r in DEFAULT_START_ROWS if r < grid.height for c in range(grid.width)
             if grid.is_free((c, r))]
    if count > len(cells):
        raise ScenarioError(f'--robots: the default warehouse has room for {len(cells)} robots, '
                            f'asked for {count}')
    return cells[:count]


def default_scenario(count: int, names: list[str] | None = None) -> FleetScenario:
    """``count`` robots (robot1, robot2, ...) on the default warehouse map, heading +x."""
    if count < 1:
        raise ScenarioError(f'--robots: need at least 1, got {count}')
    grid = load_map(DEFAULT_MAP, cell_size_m=DEFAULT_CELL_SIZE_M)
    names = names or [f'robot{i + 1}' for i in range(count)]
    robots = {}
    for name, cell in zip(names, default_start_cells(grid, count)):
        x, y = grid.cell_to_world(cell)
        robots[name] = Pose2D(x, y, 0.0)
    return FleetScenario(DEFAULT_MAP, DEFAULT_CELL_SIZE_M, robots, grid)


def write_open_floor_scenario(directory: str | Path, robots: dict[str, Pose2D],
                              cells: tuple[int, int] = (10, 10),
                              cell_size_m: float = DEFAULT_CELL_SIZE_M) -> Path:
    """Write an open floor (``cells`` = (width, height) free cells of ``cell_size_m``, no racks: the
    report's experiments, e.g. its 2 m square from (0.25, 0.25)) and a scenario of ``robots`` on it
    to ``directory`` (open_floor.map, open_floor.yaml); returns the scenario's path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    width, height = cells
    grid = Grid(np.zeros((height, width), dtype=bool), cell_size_m=cell_size_m, name='open_floor')
    check_starts(grid, robots)
    (directory / 'open_floor.map').write_text(format_movingai_map(grid))
    scenario = directory / 'open_floor.yaml'
    scenario.write_text(yaml.safe_dump({
        'map': 'open_floor.map', 'cell_size_m': float(cell_size_m),
        'robots': [{'name': n, 'start': {'x': float(p.x), 'y': float(p.y), 'theta': float(p.theta)}}
                   for n, p in robots.items()]}, sort_keys=False))
    return scenario
