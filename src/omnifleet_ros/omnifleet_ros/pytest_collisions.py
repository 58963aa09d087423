"""A pytest plugin: a test fails on any collision in simulation that it did not expect.

Every simulator (mock_bridge, sim_mcu) logs a line per collision (omnifleet_core/sim/contacts.py);
every ``omnifleet_ros.testing.Process`` collects its output. After each test's call, the collision
lines printed since the previous check (the test's own fixtures' start-up included) are matched
against the test's ``@pytest.mark.expected_collisions(regex, ...)``; any other fails the test,
quoting the lines. Load it from a conftest.py: ``from omnifleet_ros.pytest_collisions import *``.
"""
from __future__ import annotations

import re

import pytest

from omnifleet_ros.testing import new_collision_lines

__all__ = ['pytest_configure', 'pytest_runtest_call']


def pytest_configure(config) -> None:
    config.addinivalue_line(
        'markers', 'expected_collisions(*regexes): simulator collision lines this test causes on '
                   'purpose (re.search on the line); any other collision fails the test')


def unexpected(lines: list[str], patterns: list[str]) -> list[str]:
    return [line for line in lines if not any(re.search(p, line) for p in patterns)]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    try:
        result = yield
    except BaseException:
        new_collision_lines()        # the test failed already; do not blame the next one
        raise
    patterns = [p for mark in item.iter_markers('expected_collisions') for p in mark.args]
    bad = unexpected(new_collision_lines(), patterns)
    if bad:
        raise AssertionError(f'{len(bad)} collision(s) in simulation that the test did not expect:\n'
                             + '\n'.join(bad))
    return result
