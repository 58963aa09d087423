"""RateDivider: about one reading per period out of a faster, jittery stream (omnifleet_core.sampling)."""
import numpy as np
import pytest

from omnifleet_core.sampling import RateDivider


def taken(times, rate_hz):
    divider = RateDivider(rate_hz)
    return [t for t in times if divider.due(t)]


def test_50_hz_readings_with_jitter_give_25_hz_without_a_skipped_period():
    rng = np.random.default_rng(3)
    times = np.cumsum(0.02 + rng.uniform(-0.005, 0.005, 5000))
    out = np.array(taken(times, 25.0))
    gaps = np.diff(out)
    assert len(out) / (times[-1] - times[0]) == pytest.approx(25.0, rel=0.01)
    assert gaps.max() < 0.04 + 0.025 + 1e-9         # at most one reading (<= 25 ms) late
    exact = taken(np.arange(0, 10, 0.02), 25.0)
    assert np.allclose(np.diff(exact), 0.04)       # every second reading


def test_slower_readings_are_all_taken_and_a_gap_starts_over():
    assert len(taken(np.arange(0, 4, 0.04), 25.0)) == 100
    assert len(taken(np.arange(0, 4, 0.1), 25.0)) == 40
    out = taken(list(np.arange(0, 1, 0.02)) + list(5 + np.arange(0, 1, 0.02)), 25.0)
    assert 5.0 in out and len(out) == 50


def test_a_faster_stream_averages_the_rate():
    times = np.arange(0, 20, 0.01)
    assert len(taken(times, 25.0)) / 20 == pytest.approx(25.0, rel=0.01)


@pytest.mark.parametrize('rate', [0.0, -1.0, float('inf'), float('nan')])
def test_a_bad_rate_is_refused(rate):
    with pytest.raises(ValueError, match='rate_hz'):
        RateDivider(rate)
