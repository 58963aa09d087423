"""The compiled planning core (package ``omnifleet_native``, C++17 + pybind11, src/omnifleet_native).

:func:`load` imports it once and checks that it was built from the sources beside this checkout: the
module carries the SHA-256 of its C++ sources (``SOURCE_HASH``, computed by its CMakeLists.txt), and
when ``src/omnifleet_native/src`` is found next to this file (the symlink install of ``scripts/setup``)
the same hash is computed here. A missing module or a different hash raises :class:`NativeCoreError`
naming the fix; nothing falls back to other code silently. (A copy install on a ROS 2 machine has no
sources beside it; there the installed module is used as built.)

The pure-Python planners (:mod:`.lacam`, :func:`.distance.bfs_distances`) stay the reference that the
tests compare the core against.
"""
from __future__ import annotations

import hashlib
import time
from pathlib import Path

from .clock import current_clock, now
from .grid import Cell, Grid

BUILD_HINT = 'run scripts/setup (or colcon build) and source scripts/env.sh (or install/setup.bash)'


class NativeCoreError(RuntimeError):
    """The compiled planning core is not built, not on the Python path, or older than its sources."""


_module = None


def sources_dir() -> Path | None:
    """src/omnifleet_native/src of the checkout this file belongs to, if there is one."""
    here = Path(__file__).resolve()
    if len(here.parents) < 5:
        return None
    candidate = here.parents[4] / 'src' / 'omnifleet_native' / 'src'
    return candidate if candidate.is_dir() else None


def source_hash(directory: Path) -> str:
    """The recipe of src/omnifleet_native/CMakeLists.txt: SHA-256 over '<file sha256>\\n' of each
    *.cpp / *.hpp in name order."""
    files = sorted([*directory.glob('*.cpp'), *directory.glob('*.hpp')], key=lambda p: p.name)
    text = ''.join(hashlib.sha256(p.read_bytes()).hexdigest() + '\n' for p in files)
    return hashlib.sha256(text.encode()).hexdigest()


def load():
    """The ``omnifleet_native`` module, checked (see the module docstring); raises NativeCoreError."""
    global _module
    if _module is None:
        try:
            import omnifleet_native
        except ImportError as err:
            raise NativeCoreError(f'the compiled planning core (omnifleet_native) is not built or not on the '
                                  f'Python path ({err}): {BUILD_HINT}') from None
        src = sources_dir()
        if src is not None:
            expected = source_hash(src)
            if omnifleet_native.SOURCE_HASH != expected:
                raise NativeCoreError(f'the compiled planning core {omnifleet_native.__file__} was built from other '
                                      f'sources than {src} (stale build): {BUILD_HINT}')
        _module = omnifleet_native
    return _module


def free_cells(grid: Grid):
    """1 for a free cell, 0 for a blocked one, in flat index order (uint8), cached on the grid."""
    import numpy as np

    cached = getattr(grid, '_native_free', None)
    if cached is None:
        cached = np.ascontiguousarray((~grid.blocked).ravel(), dtype=np.uint8)
        object.__setattr__(grid, '_native_free', cached)
    return cached


def bfs_tables(grid: Grid, sources: list[int]):
    """BFS distances (int32 array (len(sources), cells), -1 unreachable) from each flat index."""
    return load().bfs_tables(free_cells(grid), grid.width, grid.height, list(sources))


def _on_cpu_clock() -> bool:
    clock = current_clock()
    if clock is time.process_time:
        return True
    if clock in (time.perf_counter, time.monotonic, time.time):
        return False
    raise NativeCoreError(f'the compiled planning core measures time on time.process_time or '
                          f'time.perf_counter only, not on {clock!r}')


LACAM_OPTIONS: dict = {}
"""Options passed to the core's LaCAM* (keys of ofn::Options in core.hpp); empty = the core's defaults."""


def plan_lacam_native(grid: Grid, starts: list[Cell], goals: list[Cell], deadline: float,
                      refine_time_s: float = 0.0, seed: int = 0, stats: dict | None = None,
                      options: dict | None = None) -> list[list[Cell]] | None:
    """LaCAM* in the compiled core: paths (cells per timestep, all of the plan's length) or None.

    The first plan is returned at once when ``refine_time_s`` is 0; otherwise the search (LaCAM*) and
    iterative refinement go on improving it for up to ``refine_time_s`` more, never past ``deadline``
    (a :func:`clock.now` reading).
    """
    module = load()
    cpu = _on_cpu_clock()
    budget = max(0.0, deadline - now())
    out = module.lacam(free_cells(grid), grid.width, grid.height, [grid.index(s) for s in starts],
                       [grid.index(g) for g in goals], budget, float(refine_time_s), cpu, int(seed) & 0xFFFFFFFF,
                       dict(LACAM_OPTIONS if options is None else options))
    if stats is not None:
        stats['lacam_exhausted'] = bool(out['exhausted']) and not out['solved']
        stats['lacam_iterations'] = out['iterations']
        stats['lacam_configurations'] = out['configurations']
        stats['lacam_core'] = 'native'
        stats['lacam_stop'] = out['stop']
        stats['lacam_scatter_s'] = out['scatter_s']
        if out['solved']:
            stats['lacam_first_solution_s'] = out['first_solution_s']
            stats['lacam_first_sum_of_costs'] = out['first_sum_of_costs']
            stats['lacam_refine_rounds'] = out['refine_rounds']
            stats['lacam_refine_improvements'] = out['refine_improvements']
    if not out['solved']:
        return None
    w = grid.width
    configs = out['configs'].T                     # (robots, timesteps) flat indices
    cols, rows = (configs % w).tolist(), (configs // w).tolist()
    return [list(zip(c, r)) for c, r in zip(cols, rows)]
