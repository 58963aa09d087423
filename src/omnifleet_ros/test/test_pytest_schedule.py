"""The suite's schedule (omnifleet_ros/pytest_schedule.py): the listed long files are collected
first, in their order, each file's tests in their own order, the other files after them."""
from __future__ import annotations

from pathlib import Path

from omnifleet_ros import pytest_schedule
from omnifleet_ros.pytest_schedule import LONG_FIRST, file_rank

pytest_plugins = ['pytester']
ROOT = Path(__file__).resolve().parents[3]


def test_every_listed_file_exists():
    assert len(set(LONG_FIRST)) == len(LONG_FIRST)
    assert [f for f in LONG_FIRST if not (ROOT / f).is_file()] == []


def test_listed_files_rank_in_their_order_and_others_after():
    assert [file_rank(ROOT / f, ROOT) for f in LONG_FIRST] == list(range(len(LONG_FIRST)))
    assert file_rank(ROOT / 'test' / 'test_fleet_discovery.py', ROOT) == len(LONG_FIRST)
    assert file_rank(Path('/elsewhere/test/test_island_faults.py'), ROOT) == len(LONG_FIRST)


def test_collection_puts_a_listed_file_first_and_keeps_the_order_within_files(pytester, monkeypatch):
    # A name of its own: pytester collects in this process, where a worker of the suite may have
    # imported the real test modules of LONG_FIRST ("import file mismatch").
    long_file = Path('sub/test_schedule_long.py')
    monkeypatch.setattr(pytest_schedule, 'LONG_FIRST', ('sub/test_other.py', long_file.as_posix()))
    pytester.makepyfile(**{'test_a': 'def test_a1():\n    pass\n\ndef test_a2():\n    pass\n',
                           'test_z': 'def test_z1():\n    pass\n'})
    (pytester.path / long_file.parent).mkdir(parents=True)
    (pytester.path / long_file).write_text('def test_l2():\n    pass\n\ndef test_l1():\n    pass\n')
    result = pytester.runpytest('-p', 'omnifleet_ros.pytest_schedule', '--collect-only',
                                '-q', '--rootdir', str(pytester.path))
    ids = [line for line in result.stdout.lines if '::' in line]
    assert ids == [f'{long_file.as_posix()}::test_l2', f'{long_file.as_posix()}::test_l1',
                   'test_a.py::test_a1', 'test_a.py::test_a2', 'test_z.py::test_z1'], ids
