"""The collision check of every simulator test (omnifleet_ros/pytest_collisions.py): a test whose
processes print a collision line fails, unless the line matches its expected_collisions marker."""
from __future__ import annotations

import textwrap

pytest_plugins = ['pytester']

INNER = '''
import sys
import pytest
from omnifleet_ros.testing import Process

LINE = ('[WARN] [1.0] [mock_bridge]: collision: robot2 ran into blocked cell (1, 1) at '
        '(0.750, 0.500) m, closing at 0.100 m/s; robot2 stopped')


def simulate():
    with Process([sys.executable, '-c', f'print({LINE!r})'], name='mock_bridge') as p:
        p.wait_for_line('collision: ', 20)


def test_unexpected():
    simulate()


@pytest.mark.expected_collisions(r'robot2 ran into blocked cell \\(1, 1\\)')
def test_expected():
    simulate()


@pytest.mark.expected_collisions(r'robot1 ran into')
def test_expected_another():
    simulate()


def test_quiet():
    pass
'''


def test_a_collision_line_fails_the_test_that_did_not_expect_it(pytester):
    pytester.makeconftest('from omnifleet_ros.pytest_collisions import *  # noqa\n')
    pytester.makepyfile(test_inner=textwrap.dedent(INNER))
    result = pytester.runpytest_inprocess('-p', 'no:cacheprovider', '-q')
    result.assert_outcomes(passed=2, failed=2)
    out = result.stdout.str()
    assert 'FAILED test_inner.py::test_unexpected' in out
    assert 'FAILED test_inner.py::test_expected_another' in out
    assert "1 collision(s) in simulation that the test did not expect" in out
    assert 'mock_bridge: [WARN] [1.0] [mock_bridge]: collision: robot2 ran into blocked cell' in out


RERUN = '''
import sys
from pathlib import Path
from omnifleet_ros.testing import Process

LINE = ('[WARN] [1.0] [mock_bridge]: collision: robot1 and robot2 touched at (0.5, 0.25) m, '
        'closing at 0.100 m/s; both stopped')


def test_flaky(tmp_path_factory):
    marker = Path(tmp_path_factory.getbasetemp()) / 'ran-once'
    first = not marker.exists()
    marker.touch()
    assert not first, 'fails the first time only'


def test_collides_and_fails_otherwise():
    with Process([sys.executable, '-c', f'print({LINE!r})'], name='mock_bridge') as p:
        p.wait_for_line('collision: ', 20)
    assert False, 'another failure'
'''


def test_with_reruns_a_flake_is_run_again_but_a_collision_never(pytester):
    pytester.makeconftest('from omnifleet_ros.pytest_collisions import *  # noqa\n')
    pytester.makepyfile(test_rerun=textwrap.dedent(RERUN))
    result = pytester.runpytest_inprocess('-p', 'no:cacheprovider', '-q', '--reruns', '1', '-rfR')
    result.assert_outcomes(passed=1, failed=1)
    out = result.stdout.str()
    assert '1 failed, 1 passed, 1 rerun' in out
    assert 'RERUN test_rerun.py::test_flaky' in out
    assert 'RERUN test_rerun.py::test_collides' not in out
    # The collision is the failure, not the test's other assertion.
    assert 'FAILED test_rerun.py::test_collides_and_fails_otherwise' in out
    assert 'E               AssertionError: 1 collision(s) in simulation' in out
    assert out.count('E       AssertionError: another failure') == 1      # run once only
