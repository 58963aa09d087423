"""Write one benchmark's section of bench/RESULTS.md, leaving the other sections as they are.

Each benchmark owns the text between ``<!-- BEGIN name -->`` and ``<!-- END name -->``; a section that
does not exist yet is appended. Usage: ``write_section('tracking', markdown_text)``.
"""
from __future__ import annotations

import re
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / 'RESULTS.md'
HEADER = ('# Benchmark results\n\n'
          'Each section is written by the benchmark named in it, with the command that made it. '
          'Timings are from this project\'s 2-core machine; compare ratios measured in one run.\n')


def write_section(name: str, body: str, path: Path = RESULTS) -> None:
    """Replace (or append) the section ``name`` of the results file with ``body`` (Markdown)."""
    text = path.read_text(encoding='utf-8') if path.exists() else HEADER
    begin, end = f'<!-- BEGIN {name} -->', f'<!-- END {name} -->'
    block = f'{begin}\n{body.strip()}\n{end}'
    pattern = re.compile(re.escape(begin) + r'.*?' + re.escape(end), re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text)
    else:
        text = text.rstrip('\n') + '\n\n' + block + '\n'
    path.write_text(text, encoding='utf-8')
