"""A pytest plugin: the suite's longest test files first, so that they do not set the tail.

scripts/test runs pytest-xdist with ``--dist loadfile`` (each file on one worker) and
``--no-loadscope-reorder``: the workers take the files in collection order (xdist's default order,
most tests first, put the core's many short property tests ahead of the few long launched fleets,
and a long file started last ran on alone). This plugin moves the files of ``LONG_FIRST`` (longest
first; worker seconds of their tests in fresh-clone suites on this 2-core machine, `--durations`)
to the front; every other file keeps its place, and the tests of a file keep their order.
scripts/test loads it with ``-p omnifleet_ros.pytest_schedule``.
"""
from __future__ import annotations

from pathlib import Path

# Relative to the repository root; test_pytest_schedule.py checks that each exists.
LONG_FIRST = (
    'test/test_island_faults.py',
    'test/test_fleet_ros.py',
    'test/test_supervision.py',
    'test/test_tasks_dds.py',
    'test/test_fuzz_goals.py',
    'src/omnifleet_ros/test/test_navigate_server.py',
    'test/test_no_stuck_state.py',
    'test/test_diagnostics_bag.py',
    'test/test_pair_task_dds.py',
    'src/omnifleet_ros/test/test_docking_dds.py',
    'test/test_pair_in_fleet.py',
    'test/test_dashboard_fleet.py',
    'src/omnifleet_ros/test/test_calibrate_ros.py',
    'src/omnifleet_ros/test/test_localization_node.py',
    'test/test_sim_serial_square.py',
    'test/test_dashboard.py',
    'src/omnifleet_core/test/test_plant.py',
    'test/test_split_launch.py',
)


def file_rank(path: Path, root: Path) -> int:
    """The place of ``path``'s file in LONG_FIRST; every other file after them (rank len)."""
    try:
        return LONG_FIRST.index(path.resolve().relative_to(root.resolve()).as_posix())
    except ValueError:          # not below root, or not listed
        return len(LONG_FIRST)


def pytest_collection_modifyitems(config, items) -> None:
    # scripts/test's rootdir is the repository root (the common ancestor of its test paths).
    items.sort(key=lambda item: file_rank(Path(item.path), config.rootpath))  # stable sort
