"""The shift's task stream and figures (omnifleet_core.fleet.shift), on the default warehouse map."""
from __future__ import annotations

import math

import pytest

from omnifleet_core.fleet.scenario import DEFAULT_MAP
from omnifleet_core.fleet.shift import (PAIR_HEADING_RAD, TaskRecord, busy_intervals, shift_figures,
                                        task_stream)
from omnifleet_core.fleet.tasks import check_task
from omnifleet_core.planning import load_map
from omnifleet_core.planning.distance import DistanceCache

FITS = load_map(DEFAULT_MAP).inflated(0.15)
CACHE = DistanceCache(FITS)


def test_the_stream_is_seeded_valid_and_poisson_like():
    a = task_stream(FITS, 10.0, 6.0, seed=3, pair_share=0.25)
    assert a == task_stream(FITS, 10.0, 6.0, seed=3, pair_share=0.25)
    assert a != task_stream(FITS, 10.0, 6.0, seed=4, pair_share=0.25)
    assert 40 <= len(a) <= 85, len(a)                 # 60 expected; a Poisson count within ~3 sigma
    assert [t.at_s for t in a] == sorted(t.at_s for t in a) and a[-1].at_s <= 600.0
    assert len({t.spec.name for t in a}) == len(a)
    pairs = [t for t in a if t.spec.needs_pair]
    assert 0.1 * len(a) <= len(pairs) <= 0.45 * len(a), len(pairs)
    for t in a:
        reason, pick, drop = check_task(t.spec, FITS, CACHE)
        assert reason is None, (t, reason)
        assert CACHE.to(drop)[FITS.index(pick)] >= 4
        if t.spec.needs_pair:                       # along one horizontal aisle
            assert pick[1] == drop[1] and t.spec.pickup[2] == PAIR_HEADING_RAD


def test_the_stream_avoids_the_given_cells_and_refuses_bad_arguments():
    avoid = {(c, 0) for c in range(25)}
    for t in task_stream(FITS, 5.0, 10.0, seed=1, avoid=avoid):
        assert FITS.world_to_cell(*t.spec.pickup[:2]) not in avoid
        assert FITS.world_to_cell(*t.spec.dropoff[:2]) not in avoid
    assert not [t for t in task_stream(FITS, 5.0, 10.0, seed=1, pair_share=0.0) if t.spec.needs_pair]
    for kwargs, field in ((dict(minutes=-1.0), 'minutes'), (dict(rate_per_min=0.0), 'rate_per_min'),
                          (dict(rate_per_min=math.nan), 'rate_per_min'),
                          (dict(pair_share=1.5), 'pair_share')):
        args = dict(minutes=1.0, rate_per_min=1.0, seed=0) | kwargs
        with pytest.raises(ValueError, match=f'^{field}:'):
            task_stream(FITS, **args)


def test_busy_intervals_follow_the_feedback():
    fb = [(1.0, 'queued', []), (2.0, 'assigned', ['robot1']), (3.0, 'to_pickup', ['robot1']),
          (5.0, 'queued', []), (6.0, 'to_pickup', ['robot2']), (8.0, 'loaded', ['robot2'])]
    assert busy_intervals(fb, 10.0) == [('robot1', 3.0, 5.0), ('robot2', 6.0, 10.0)]
    pair = [(0.0, 'to_pickup', ['robot1', 'robot2']), (4.0, 'to_dropoff', ['robot1', 'robot2'])]
    assert busy_intervals(pair, 9.0) == [('robot1', 0.0, 9.0), ('robot2', 0.0, 9.0)]
    assert busy_intervals(pair, -1.0) == [('robot1', 0.0, 4.0), ('robot2', 0.0, 4.0)]


def rec(name, accepted_s, ended_s, state='delivered', busy=(), error='', pair=False):
    return TaskRecord(name, pair, accepted_s, True, '', accepted_s, state, error, [], ended_s,
                      1, list(busy))


def test_figures_throughput_latency_utilisation_and_the_verdict():
    records = [rec('a', 0.0, 50.0, busy=[('r1', 5.0, 50.0)]),
               rec('b', 10.0, 70.0, busy=[('r2', 20.0, 70.0)]),
               rec('c', 30.0, 130.0, busy=[('r1', 40.0, 130.0)]),   # overlaps a's on r1
               rec('d', 60.0, 100.0, state='failed', error='its move failed: blocked'),
               TaskRecord('e', False, 65.0, False, 'pickup: outside the map')]
    f = shift_figures(records, ['r1', 'r2', 'r3'], 120.0)
    assert (f['sent'], f['accepted'], f['rejected'], f['delivered'], f['failed']) == (5, 4, 1, 3, 1)
    assert f['span_s'] == 130.0 and f['delivered_per_minute'] == [1, 1, 1]
    assert f['latency_s'] == [50.0, 60.0, 100.0] and f['latency_p50_s'] == 60.0
    assert f['latency_max_s'] == 100.0 and f['latency_p90_s'] == pytest.approx(92.0)
    assert f['utilisation']['r1'] == pytest.approx(125.0 / 130.0)       # the union, not the sum
    assert f['utilisation']['r2'] == pytest.approx(50.0 / 130.0) and f['utilisation']['r3'] == 0
    assert f['throughput_per_min'] == pytest.approx(3 / (130 / 60))
    assert f['all_accounted'] and f['unaccounted'] == []
    # Open, canceled, or failed without a reason: not accounted for.
    worse = records + [rec('f', 70.0, -1.0, state=''), rec('g', 70.0, 90.0, state='canceled'),
                       rec('h', 70.0, 90.0, state='failed', error=' ')]
    f = shift_figures(worse, ['r1'], 120.0)
    assert not f['all_accounted'] and f['unaccounted'] == ['f', 'g', 'h'] and f['open'] == 1
