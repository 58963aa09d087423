"""The re-run report of scripts/test (omnifleet_ros/pytest_reruns.py): a test that fails once and
passes on its re-run has its first failure, and the output it captured, in the summary."""
from __future__ import annotations

pytest_plugins = ['pytester']

INNER = '''
import os


def test_fails_once(tmp_path_factory):
    marker = tmp_path_factory.getbasetemp() / 'ran-once'
    print('the process tail a test prints')
    if not marker.exists():
        marker.touch()
        assert 2 + 2 == 5, 'the first run fails'


def test_passes():
    pass
'''


def test_a_rerun_tests_first_failure_and_output_are_in_the_summary(pytester):
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_subprocess('-p', 'omnifleet_ros.pytest_reruns', '--reruns', '1')
    assert result.parseoutcomes().get('rerun') == 1 and result.parseoutcomes()['passed'] == 2
    out = result.stdout.str()
    section = out[out.index('first failures of re-run tests'):]
    assert '--- test_inner.py::test_fails_once' in section
    assert 'AssertionError: the first run fails' in section
    assert 'the process tail a test prints' in section
    assert 'test_passes' not in section


def test_no_section_without_reruns(pytester):
    pytester.makepyfile(test_inner='def test_passes():\n    pass\n')
    result = pytester.runpytest_subprocess('-p', 'omnifleet_ros.pytest_reruns', '--reruns', '1')
    result.assert_outcomes(passed=1)
    assert 'first failures of re-run tests' not in result.stdout.str()
