"""A node's state kept in a small JSON file so that a restarted process takes up where it was.

Written whole and atomically (a temporary file beside it, then ``os.replace``), so that a process
killed mid-write leaves the previous state, never half a file. Read back with :func:`read_state`:
None when there is no file yet; a file that cannot be read, or that was written for other robots,
raises ValueError naming the file and the problem.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path


def write_state(path: str | Path, data: dict) -> None:
    path = Path(path)
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(json.dumps(data, separators=(',', ':')))
    os.replace(tmp, path)


def read_state(path: str | Path, robots: list[str], fields: dict[str, int]) -> dict | None:
    """The saved ``{robot: {field: [floats]}}`` for exactly ``robots``, each field with the given
    number of finite floats; None when the file does not exist."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        return None
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ValueError(f'state file {path}: not JSON ({exc})') from None
    saved = data.get('robots') if isinstance(data, dict) else None
    if not isinstance(saved, dict) or sorted(saved) != sorted(robots):
        found = sorted(saved) if isinstance(saved, dict) else None
        raise ValueError(f'state file {path}: holds robots {found}, this process hosts {robots}')
    for name in robots:
        for key, n in fields.items():
            values = saved[name].get(key) if isinstance(saved[name], dict) else None
            if (not isinstance(values, list) or len(values) != n
                    or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)):
                raise ValueError(f'state file {path}: robots.{name}.{key}: need {n} finite numbers, '
                                 f'got {values!r}')
    return saved
