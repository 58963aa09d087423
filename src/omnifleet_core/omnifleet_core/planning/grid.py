"""Occupancy grids for fleet planning: MovingAI ``.map`` files and Nav2 ``.yaml`` + ``.pgm`` maps.

One type, :class:`Grid`, holds a boolean ``blocked`` array indexed ``[row, col]`` with rows in file
order (the first text row of a ``.map``, the first pixel row of a ``.pgm``, is row 0). A cell is named
``(col, row)`` = ``(x, y)`` everywhere in the planners.

World transform (map frame, metres), the same as a nav_msgs/OccupancyGrid with origin (0, 0) whose
data row r is grid row r: the centre of cell (col, row) is at ``((col + 0.5) * s, (row + 0.5) * s)``
for the cell size ``s`` [m] (0.5 m by default for MovingAI maps, the yaml ``resolution`` for Nav2 maps).
A Nav2 yaml's ``origin`` is kept in :attr:`Grid.source_origin_m` for reference but not applied: the
planning frame has its origin at the corner of cell (0, 0).

Robot footprint: :meth:`Grid.inflated` returns the grid of cells where a disc of the robot's radius
(plus clearance) centred on the cell centre touches no blocked cell and stays inside the map.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

Cell = tuple[int, int]
"""A grid cell ``(col, row)`` = ``(x, y)``; (0, 0) is the first cell of the first row in the file."""

DEFAULT_CELL_SIZE_M = 0.5
MOVINGAI_PASSABLE = frozenset('.GSE')
"""Free terrain: ground, swamp, and 'E' (the emitter cells of the League of Robot Runners maps)."""
MOVINGAI_BLOCKED = frozenset('@OTW')


class MapFormatError(ValueError):
    """A map or scenario file that cannot be read; the message names the file and the problem."""


@dataclass
class Grid:
    """A 4-connected occupancy grid.

    Attributes:
        blocked: bool array of shape (height, width), ``blocked[row, col]`` True for obstacles.
        cell_size_m: edge length s of a cell [m].
        name: where the grid came from (file name), for messages.
        source_origin_m: the Nav2 yaml ``origin`` (x, y, yaw) if the grid came from one (not applied).
    """

    blocked: np.ndarray
    cell_size_m: float = DEFAULT_CELL_SIZE_M
    name: str = 'grid'
    source_origin_m: tuple[float, float, float] | None = None
    _neighbours: list | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.blocked = np.ascontiguousarray(np.asarray(self.blocked, dtype=bool))
        if self.blocked.ndim != 2 or self.blocked.size == 0:
            raise ValueError(f'blocked: expected a non-empty 2-D array, got shape {self.blocked.shape}')
        if not (self.cell_size_m > 0 and math.isfinite(self.cell_size_m)):
            raise ValueError(f'cell_size_m: must be a positive number of metres, got {self.cell_size_m}')

    # ----- shape and cells -------------------------------------------------------------------------
    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.blocked.shape[1])

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.blocked.shape[0])

    @property
    def free_cell_count(self) -> int:
        return int(self.blocked.size - np.count_nonzero(self.blocked))

    def in_bounds(self, cell: Cell) -> bool:
        col, row = cell
        return 0 <= col < self.width and 0 <= row < self.height

    def is_free(self, cell: Cell) -> bool:
        """True if ``cell`` is inside the map and not blocked."""
        return self.in_bounds(cell) and not self.blocked[cell[1], cell[0]]

    def index(self, cell: Cell) -> int:
        """Flat index ``row * width + col`` of a cell (used by the planners internally)."""
        return cell[1] * self.width + cell[0]

    def cell_of(self, index: int) -> Cell:
        """The cell ``(col, row)`` of a flat index."""
        row, col = divmod(index, self.width)
        return (col, row)

    def neighbours(self, cell: Cell) -> list[Cell]:
        """The free 4-connected neighbours of ``cell`` (east, west, south, north order)."""
        col, row = cell
        out = []
        for c, r in ((col + 1, row), (col - 1, row), (col, row + 1), (col, row - 1)):
            if self.is_free((c, r)):
                out.append((c, r))
        return out

    def neighbour_table(self) -> list[tuple[int, ...]]:
        """For each flat index, the flat indices of its free 4-neighbours (empty for blocked cells).

        Computed once and cached; the planners' inner loops use it.
        """
        if self._neighbours is None:
            w, h = self.width, self.height
            free = ~self.blocked.ravel()
            table: list[tuple[int, ...]] = []
            for i in range(w * h):
                if not free[i]:
                    table.append(())
                    continue
                row, col = divmod(i, w)
                nb = []
                if col + 1 < w and free[i + 1]:
                    nb.append(i + 1)
                if col > 0 and free[i - 1]:
                    nb.append(i - 1)
                if row + 1 < h and free[i + w]:
                    nb.append(i + w)
                if row > 0 and free[i - w]:
                    nb.append(i - w)
                table.append(tuple(nb))
            self._neighbours = table
        return self._neighbours

    # ----- world transform -------------------------------------------------------------------------
    def cell_to_world(self, cell: Cell) -> tuple[float, float]:
        """Centre of ``cell`` in the map frame [m]: ((col + 0.5) * s, (row + 0.5) * s)."""
        s = self.cell_size_m
        return ((cell[0] + 0.5) * s, (cell[1] + 0.5) * s)

    def world_to_cell(self, x_m: float, y_m: float) -> Cell:
        """The cell containing the map-frame point (x_m, y_m) [m]; ValueError if outside the map."""
        s = self.cell_size_m
        width, height = self.width * s, self.height * s
        # Compared before the cell arithmetic: floor(x / s) of a huge finite x overflows.
        if not (0.0 <= x_m < width and 0.0 <= y_m < height):
            raise ValueError(f'point ({x_m:.3f}, {y_m:.3f}) m is outside the map '
                             f'({width:.3f} x {height:.3f} m)')
        col, row = math.floor(x_m / s), math.floor(y_m / s)
        if not self.in_bounds((col, row)):
            raise ValueError(f'point ({x_m:.3f}, {y_m:.3f}) m is outside the map '
                             f'({self.width * s:.3f} x {self.height * s:.3f} m)')
        return (col, row)

    def path_to_world(self, path: list[Cell]) -> list[tuple[float, float]]:
        """Cell centres [m] of a path, one per timestep."""
        return [self.cell_to_world(c) for c in path]

    # ----- footprint -------------------------------------------------------------------------------
    def inflated(self, robot_radius_m: float, clearance_m: float = 0.0) -> 'Grid':
        """The grid of cells in which a robot of radius ``robot_radius_m`` (+ ``clearance_m``) fits.

        A cell stays free only if the disc of that radius around its centre overlaps no blocked cell
        (touching is allowed) and lies inside the map. Radii up to s/2 keep the grid unchanged
        apart from the map border rule.
        """
        radius = float(robot_radius_m) + float(clearance_m)
        if not (radius >= 0 and math.isfinite(radius)):
            raise ValueError(f'robot_radius_m + clearance_m: must be >= 0 m, got {radius}')
        s = self.cell_size_m
        h, w = self.blocked.shape
        reach = int(math.ceil(radius / s))
        padded = np.ones((h + 2 * reach, w + 2 * reach), dtype=bool)  # outside the map is blocked
        padded[reach:reach + h, reach:reach + w] = self.blocked
        out = self.blocked.copy()
        for dr in range(-reach, reach + 1):
            for dc in range(-reach, reach + 1):
                if dr == 0 and dc == 0:
                    continue
                gap_x = max(0.0, abs(dc) * s - 0.5 * s)
                gap_y = max(0.0, abs(dr) * s - 0.5 * s)
                if math.hypot(gap_x, gap_y) >= radius - 1e-12:
                    continue
                out |= padded[reach + dr:reach + dr + h, reach + dc:reach + dc + w]
        return Grid(out, cell_size_m=s, name=f'{self.name} (inflated {radius:.3f} m)',
                    source_origin_m=self.source_origin_m)

    # ----- OccupancyGrid-style data ----------------------------------------------------------------
    def to_occupancy_data(self) -> list[int]:
        """Row-major int8 values as in nav_msgs/OccupancyGrid.data: 100 blocked, 0 free."""
        return (self.blocked.ravel().astype(np.int8) * 100).tolist()

    @classmethod
    def from_occupancy(cls, width: int, height: int, data, resolution_m: float,
                       occupied_threshold: int = 50, unknown_is_blocked: bool = True,
                       name: str = 'occupancy_grid') -> 'Grid':
        """A grid from nav_msgs/OccupancyGrid fields (data row r becomes grid row r).

        Values >= ``occupied_threshold`` are blocked; -1 (unknown) is blocked unless
        ``unknown_is_blocked`` is False.
        """
        values = np.asarray(data, dtype=np.int16)
        if values.size != width * height:
            raise ValueError(f'data: expected width*height = {width * height} values, got {values.size}')
        values = values.reshape(height, width)
        blocked = values >= occupied_threshold
        if unknown_is_blocked:
            blocked |= values < 0
        return cls(blocked, cell_size_m=float(resolution_m), name=name)


# ----- MovingAI --------------------------------------------------------------------------------------
def parse_movingai_map(text: str, name: str = 'map', cell_size_m: float = DEFAULT_CELL_SIZE_M) -> Grid:
    """Parse the text of a MovingAI ``.map`` file (``type``, ``height``, ``width``, ``map``, rows)."""
    lines = text.splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip().lower() != 'map':
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0].lower()] = parts[1]
        elif parts:
            raise MapFormatError(f'{name}: line {i + 1}: expected "key value" header, got {lines[i]!r}')
        i += 1
    if i == len(lines):
        raise MapFormatError(f'{name}: no "map" line found')
    try:
        height, width = int(header['height']), int(header['width'])
    except (KeyError, ValueError) as exc:
        raise MapFormatError(f'{name}: header needs integer "height" and "width" ({exc})') from None
    rows = [ln.rstrip('\r\n') for ln in lines[i + 1:i + 1 + height]]
    if len(rows) != height:
        raise MapFormatError(f'{name}: expected {height} map rows, found {len(rows)}')
    blocked = np.zeros((height, width), dtype=bool)
    for r, row in enumerate(rows):
        if len(row) < width:
            raise MapFormatError(f'{name}: map row {r} has {len(row)} characters, expected {width}')
        for c, ch in enumerate(row[:width]):
            if ch in MOVINGAI_PASSABLE:
                continue
            if ch in MOVINGAI_BLOCKED:
                blocked[r, c] = True
            else:
                raise MapFormatError(f'{name}: map row {r} column {c}: unknown terrain {ch!r}')
    return Grid(blocked, cell_size_m=cell_size_m, name=name)


def load_movingai_map(path: str | Path, cell_size_m: float = DEFAULT_CELL_SIZE_M) -> Grid:
    """Load a MovingAI ``.map`` file."""
    path = Path(path)
    try:
        text = path.read_text(encoding='ascii', errors='strict')
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFormatError(f'{path}: cannot read map ({exc})') from None
    return parse_movingai_map(text, name=path.name, cell_size_m=cell_size_m)


def format_movingai_map(grid: Grid) -> str:
    """The MovingAI ``.map`` text of a grid ('.' free, '@' blocked)."""
    rows = [''.join('@' if b else '.' for b in row) for row in grid.blocked]
    return f'type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n' + '\n'.join(rows) + '\n'


# ----- Nav2 (map_server) yaml + pgm ------------------------------------------------------------------
def _read_pgm(path: Path) -> np.ndarray:
    """Read a binary (P5) or ASCII (P2) PGM into a uint16 array [row, col] in file order."""
    data = path.read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if pos < len(data) and data[pos:pos + 1] == b'#':
            while pos < len(data) and data[pos:pos + 1] not in (b'\n', b'\r'):
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace():
            pos += 1
        if start == pos:
            raise MapFormatError(f'{path}: truncated PGM header')
        tokens.append(data[start:pos])
    magic = tokens[0]
    try:
        width, height, maxval = (int(t) for t in tokens[1:4])
    except ValueError:
        raise MapFormatError(f'{path}: PGM header has non-integer size or maxval') from None
    if magic == b'P5':
        pos += 1  # the single whitespace after maxval
        dtype = np.dtype('>u2') if maxval > 255 else np.dtype('u1')
        count = width * height
        raw = np.frombuffer(data, dtype=dtype, count=count, offset=pos) if len(data) - pos >= count * dtype.itemsize \
            else None
        if raw is None:
            raise MapFormatError(f'{path}: PGM pixel data shorter than {width}x{height}')
        return raw.astype(np.uint16).reshape(height, width), maxval
    if magic == b'P2':
        values = data[pos:].split()
        if len(values) < width * height:
            raise MapFormatError(f'{path}: PGM pixel data shorter than {width}x{height}')
        return np.array([int(v) for v in values[:width * height]], dtype=np.uint16).reshape(height, width), maxval
    raise MapFormatError(f'{path}: not a PGM file (magic {magic!r}; P5 or P2 expected)')


def load_nav2_map(yaml_path: str | Path) -> Grid:
    """Load a Nav2 map_server map (``.yaml`` naming a ``.pgm`` image), trinary interpretation.

    A pixel's occupancy is p = (maxval - value) / maxval (or value / maxval with ``negate: 1``);
    p > ``occupied_thresh`` is blocked, p < ``free_thresh`` free, anything between unknown and
    treated as blocked. Rows stay in file order (see the module docstring).
    """
    import yaml

    from omnifleet_core.yaml_io import safe_load

    yaml_path = Path(yaml_path)
    try:
        meta = safe_load(yaml_path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise MapFormatError(f'{yaml_path}: cannot read map yaml ({exc})') from None
    if not isinstance(meta, dict):
        raise MapFormatError(f'{yaml_path}: expected a mapping with image, resolution, origin')
    for key in ('image', 'resolution'):
        if key not in meta:
            raise MapFormatError(f'{yaml_path}: missing field {key!r}')
    image = Path(str(meta['image']))
    if not image.is_absolute():
        image = yaml_path.parent / image
    try:
        resolution = float(meta['resolution'])
        occupied_thresh = float(meta.get('occupied_thresh', 0.65))
        free_thresh = float(meta.get('free_thresh', 0.25))
        negate = int(meta.get('negate', 0))
        origin = tuple(float(v) for v in meta.get('origin', (0.0, 0.0, 0.0)))
    except (TypeError, ValueError) as exc:
        raise MapFormatError(f'{yaml_path}: bad numeric field ({exc})') from None
    mode = str(meta.get('mode', 'trinary'))
    if mode not in ('trinary', 'scale'):
        raise MapFormatError(f'{yaml_path}: mode {mode!r} not supported (trinary or scale)')
    try:
        pixels, maxval = _read_pgm(image)
    except OSError as exc:
        raise MapFormatError(f'{image}: cannot read image ({exc})') from None
    value = pixels.astype(float) / float(maxval)
    occupancy = value if negate else 1.0 - value
    free = occupancy < free_thresh
    if len(origin) != 3:
        raise MapFormatError(f'{yaml_path}: origin must be [x, y, yaw]')
    return Grid(~free, cell_size_m=resolution, name=yaml_path.name, source_origin_m=origin)


def save_nav2_map(grid: Grid, yaml_path: str | Path) -> Path:
    """Write ``grid`` as a Nav2 map: ``<stem>.pgm`` (P5, 0 blocked, 254 free) next to the yaml."""
    yaml_path = Path(yaml_path)
    pgm_path = yaml_path.with_suffix('.pgm')
    pixels = np.where(grid.blocked, 0, 254).astype(np.uint8)
    header = f'P5\n# omnifleet {grid.name}\n{grid.width} {grid.height}\n255\n'.encode('ascii')
    pgm_path.write_bytes(header + pixels.tobytes())
    origin = grid.source_origin_m or (0.0, 0.0, 0.0)
    yaml_path.write_text(
        f'image: {pgm_path.name}\nmode: trinary\nresolution: {grid.cell_size_m!r}\n'
        f'origin: [{origin[0]!r}, {origin[1]!r}, {origin[2]!r}]\nnegate: 0\n'
        f'occupied_thresh: 0.65\nfree_thresh: 0.25\n', encoding='utf-8')
    return pgm_path


def load_map(path: str | Path, cell_size_m: float = DEFAULT_CELL_SIZE_M) -> Grid:
    """Load a MovingAI ``.map`` or a Nav2 ``.yaml`` map by file extension.

    ``cell_size_m`` applies to MovingAI maps; a Nav2 map carries its own ``resolution``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in ('.yaml', '.yml'):
        return load_nav2_map(path)
    if suffix == '.map':
        return load_movingai_map(path, cell_size_m=cell_size_m)
    raise MapFormatError(f'{path}: unknown map type {suffix!r} (expected .map or .yaml)')
