"""A pytest plugin: why each re-run test failed the first time, printed in the terminal summary.

pytest-rerunfailures lists a test that passed on its second run as RERUN, without the failure that
caused the re-run; that failure is the flaw to fix. This plugin keeps the tail of each first
failure's report and of its captured output (also across pytest-xdist workers: the controller
receives the workers' reports) and prints them in a "first failures of re-run tests" section. scripts/test loads it with
``-p omnifleet_ros.pytest_reruns``.
"""
from __future__ import annotations

TAIL_LINES = 60                 # of the traceback
OUTPUT_LINES = 30               # of each captured output section (the tests print their processes' tails)
_first_failures: list[tuple[str, str]] = []


def pytest_runtest_logreport(report) -> None:
    if report.outcome == 'rerun' and report.longrepr is not None:
        lines = report.longreprtext.rstrip().splitlines()[-TAIL_LINES:]
        for title, content in report.sections:
            if title.startswith('Captured'):
                lines += [f'-- {title} (last {OUTPUT_LINES} lines)',
                          *content.rstrip().splitlines()[-OUTPUT_LINES:]]
        _first_failures.append((report.nodeid, '\n'.join(lines)))


def pytest_terminal_summary(terminalreporter) -> None:
    if not _first_failures:
        return
    terminalreporter.section('first failures of re-run tests')
    for nodeid, text in _first_failures:
        terminalreporter.write_line(f'--- {nodeid}')
        terminalreporter.write_line(text)
