"""The compiled planning core (omnifleet_native) against the pure-Python reference planners.

Same validity (every plan through the independent validator), same answers where they are exact (BFS
tables, unsolvable instances), and costs within the bound stated in docs/planning.md: on these small
instances the core's first LaCAM plan costs at most 1.25 x the reference LaCAM's, and its anytime
plan (LaCAM* + refinement) never more than its first.
"""
import time

import numpy as np
import pytest

from omnifleet_core.planning import (DistanceCache, Grid, bfs_distances, check_plan, connected_components,
                                     parse_movingai_map, plan_paths, sum_of_costs_lower_bound, trim_path)
from omnifleet_core.planning import native
from omnifleet_core.planning.clock import now
from omnifleet_core.planning.lacam import plan_lacam


def random_instance(seed: int, size: int, density: float, robots: int):
    rng = np.random.default_rng(seed)
    blocked = rng.random((size, size)) < density
    labels = np.array(connected_components(Grid(blocked))).reshape(blocked.shape)
    biggest = np.bincount(labels[labels >= 0]).argmax()
    grid = Grid(labels != biggest)
    free = [(int(c), int(r)) for r, c in np.argwhere(labels == biggest)]
    starts = [free[k] for k in rng.permutation(len(free))[:robots]]
    goals = [free[k] for k in rng.permutation(len(free))[:robots]]
    return grid, starts, goals


def test_bfs_tables_equal_the_python_reference():
    grid, _s, goals = random_instance(3, 23, 0.3, 6)
    cache = DistanceCache(grid)
    for goal in goals:
        assert list(cache.to(goal)) == bfs_distances(grid, goal)


@pytest.mark.parametrize('seed', range(6))
def test_lacam_native_matches_the_reference_on_small_instances(seed):
    grid, starts, goals = random_instance(seed, 12, 0.2, 25)
    lb = sum_of_costs_lower_bound(grid, starts, goals)
    ref = plan_lacam(grid, starts, goals, now() + 10)
    assert ref is not None
    ref = [trim_path(p, g) for p, g in zip(ref, goals)]
    check_plan(grid, starts, goals, ref)
    ref_cost = sum(len(p) - 1 for p in ref)
    first = plan_paths(grid, starts, goals, algorithm='lacam', time_limit_s=10)
    assert first.solved and first.stats['lacam_core'] == 'native'
    check_plan(grid, starts, goals, first.paths)
    assert lb <= first.sum_of_costs <= 1.25 * ref_cost
    anytime = plan_paths(grid, starts, goals, algorithm='lacam', time_limit_s=10, refine_time_s=0.2)
    check_plan(grid, starts, goals, anytime.paths)
    assert anytime.stats['first_sum_of_costs'] == first.sum_of_costs   # same seed, same first plan
    assert lb <= anytime.sum_of_costs <= first.sum_of_costs
    assert anytime.stats['first_solution_s'] <= anytime.runtime_s


def test_lacam_native_proves_unsolvable_like_the_reference():
    grid = parse_movingai_map('type octile\nheight 1\nwidth 4\nmap\n....\n')
    stats = {}
    assert plan_lacam(grid, [(0, 0), (3, 0)], [(3, 0), (0, 0)], now() + 5, stats=stats) is None
    assert stats['lacam_exhausted']
    result = plan_paths(grid, [(0, 0), (3, 0)], [(3, 0), (0, 0)], algorithm='lacam', time_limit_s=5)
    assert not result.solved and 'no plan exists' in result.message


def test_lacam_native_keeps_its_time_limit_on_the_cpu_clock():
    grid, starts, goals = random_instance(11, 40, 0.2, 300)
    t0 = time.process_time()
    result = plan_paths(grid, starts, goals, algorithm='lacam', time_limit_s=0.3, refine_time_s=5,
                        clock=time.process_time)
    assert time.process_time() - t0 < 0.3 + 0.2
    assert result.runtime_s < 0.3 + 0.2
    if result.solved:
        check_plan(grid, starts, goals, result.paths)


def test_missing_build_is_a_clear_error(monkeypatch):
    import sys
    monkeypatch.setattr(native, '_module', None)
    monkeypatch.setitem(sys.modules, 'omnifleet_native', None)   # import fails as if never built
    grid = Grid(np.zeros((3, 3), dtype=bool))
    with pytest.raises(native.NativeCoreError, match='not built.*scripts/setup'):
        plan_paths(grid, [(0, 0)], [(2, 2)], algorithm='lacam')
    assert plan_paths(grid, [(0, 0)], [(2, 2)], algorithm='paper').solved   # pure Python needs no core


def test_stale_build_is_a_clear_error(monkeypatch, tmp_path):
    src = native.sources_dir()
    if src is None:
        pytest.skip('copy install: no C++ sources beside omnifleet_core to compare with')
    assert native.source_hash(src) == native.load().SOURCE_HASH
    for f in src.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / 'core.cpp').write_text((src / 'core.cpp').read_text() + '\n// edited\n')
    monkeypatch.setattr(native, '_module', None)
    monkeypatch.setattr(native, 'sources_dir', lambda: tmp_path)
    with pytest.raises(native.NativeCoreError, match='stale build'):
        native.load()
