"""Every test here fails on a collision in simulation it did not expect (omnifleet_ros.pytest_collisions).
A test marked ``scenario`` (a long run of the whole system, kept for benchmarks and opt-in runs) runs
only with ``OMNIFLEET_TEST_SCENARIOS=1 scripts/test``."""
from omnifleet_ros.pytest_collisions import *  # noqa: F401,F403
from omnifleet_ros.pytest_collisions import pytest_configure as _collisions_configure


def pytest_configure(config) -> None:
    _collisions_configure(config)
    config.addinivalue_line('markers', 'scenario: a long whole-system scenario, not in the default '
                                       'suite (OMNIFLEET_TEST_SCENARIOS=1 runs it)')
