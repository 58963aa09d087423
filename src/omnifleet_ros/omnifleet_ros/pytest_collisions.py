"""A pytest plugin: a test fails on any collision in simulation that it did not expect.

The simulator (mock_bridge, also under --sim-serial) logs a line per collision (omnifleet_core/sim/contacts.py);
every ``omnifleet_ros.testing.Process`` collects its output. After each test's call, the collision
lines printed since the previous check (the test's own fixtures' start-up included) are matched
against the test's ``@pytest.mark.expected_collisions(regex, ...)``; any other fails the test,
quoting the lines, also a test that failed otherwise (the collision is the failure then). With
pytest-rerunfailures (``--reruns N``, as scripts/test runs), a test failed by a collision is never
re-run: a collision is a safety failure, not a flake. Load it from a conftest.py:
``from omnifleet_ros.pytest_collisions import *``.
"""
from __future__ import annotations

import re

import pytest

from omnifleet_ros.testing import new_collision_lines

__all__ = ['pytest_configure', 'pytest_runtest_call']
COLLISION_FAILURE = 'collision(s) in simulation that the test did not expect'


def pytest_configure(config) -> None:
    if hasattr(config.option, 'rerun_except'):          # pytest-rerunfailures is loaded
        config.option.rerun_except = [*(config.option.rerun_except or []),
                                      re.escape(COLLISION_FAILURE)]
    config.addinivalue_line(
        'markers', 'expected_collisions(*regexes): simulator collision lines this test causes on '
                   'purpose (re.search on the line); any other collision fails the test')


def unexpected(lines: list[str], patterns: list[str]) -> list[str]:
    return [line for line in lines if not any(re.search(p, line) for p in patterns)]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    patterns = [p for mark in item.iter_markers('expected_collisions') for p in mark.args]
    try:
        result = yield
    except BaseException as failure:
        bad = unexpected(new_collision_lines(), patterns)   # not blamed on the next test
        if bad and isinstance(failure, Exception):
            raise AssertionError(f'{len(bad)} {COLLISION_FAILURE}:\n' + '\n'.join(bad)) from failure
        raise
    bad = unexpected(new_collision_lines(), patterns)
    if bad:
        raise AssertionError(f'{len(bad)} {COLLISION_FAILURE}:\n' + '\n'.join(bad))
    return result
