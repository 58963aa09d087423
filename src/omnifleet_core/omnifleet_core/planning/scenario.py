"""MovingAI ``.scen`` scenario files: one agent per line (start and goal cells), first N agents used."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .grid import Cell, MapFormatError


@dataclass(frozen=True)
class ScenarioAgent:
    """One scenario row: start and goal cells ``(col, row)`` and the file's map name and size."""

    start: Cell
    goal: Cell
    map_name: str
    map_width: int
    map_height: int


def parse_scenario(text: str, name: str = 'scen') -> list[ScenarioAgent]:
    """Parse the text of a ``.scen`` file (a ``version`` line, then tab-separated agent rows)."""
    agents: list[ScenarioAgent] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lower().startswith('version'):
            continue
        parts = line.split('\t')
        if len(parts) < 8:
            parts = line.split()
        if len(parts) < 8:
            raise MapFormatError(f'{name}: line {lineno}: expected 9 tab-separated fields, got {len(parts)}')
        try:
            width, height, sx, sy, gx, gy = (int(p) for p in parts[2:8])
        except ValueError:
            raise MapFormatError(f'{name}: line {lineno}: size and cell fields must be integers') from None
        agents.append(ScenarioAgent((sx, sy), (gx, gy), Path(parts[1]).name, width, height))
    return agents


def load_scenario(path: str | Path, agents: int | None = None) -> list[ScenarioAgent]:
    """Load a ``.scen`` file; with ``agents`` set, return its first ``agents`` rows (error if fewer)."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFormatError(f'{path}: cannot read scenario ({exc})') from None
    rows = parse_scenario(text, name=path.name)
    if agents is not None:
        if agents < 1:
            raise MapFormatError(f'agents: must be >= 1, got {agents}')
        if agents > len(rows):
            raise MapFormatError(f'{path}: asked for {agents} agents, the scenario has {len(rows)}')
        rows = rows[:agents]
    return rows
