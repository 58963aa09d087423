"""The loop round-trip estimate (control/delay.py)."""
import math

import pytest

from omnifleet_core.control.delay import LoopDelay


def test_twice_the_age_held_at_its_peak_and_halved_every_half_life():
    d = LoopDelay(half_life_s=2.0)
    assert d.update(0.05, 0.0) == pytest.approx(0.10)
    assert d.update(0.30, 0.05) == pytest.approx(0.60)        # a late pose: at once
    assert d.update(0.01, 2.05) == pytest.approx(0.30)        # one half-life later
    assert d.update(0.01, 6.05) == pytest.approx(0.075)
    assert d.update(0.20, 6.10) == pytest.approx(0.40)


def test_no_stamp_decays_and_clocks_apart_count_zero():
    d = LoopDelay(half_life_s=1.0)
    d.update(0.5, 0.0)
    assert d.update(math.nan, 1.0) == pytest.approx(0.5)
    assert d.update(-3.0, 2.0) == pytest.approx(0.25)


def test_an_unset_or_foreign_stamp_is_no_delay():
    d = LoopDelay(max_age_s=5.0)
    d.update(0.1, 0.0)
    assert d.update(1.8e9, 0.0) == pytest.approx(0.2) and d.ignored == 1    # stamp 0
    assert d.update(4.0, 0.0) == pytest.approx(8.0) and d.ignored == 1


@pytest.mark.parametrize('bad', [0.0, -1.0, math.inf, math.nan])
@pytest.mark.parametrize('name', ['half_life_s', 'max_age_s'])
def test_a_bad_setting_is_refused(name, bad):
    with pytest.raises(ValueError, match=name):
        LoopDelay(**{name: bad})
