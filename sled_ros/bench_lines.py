"""The benchmark line format: the figure lines each bench/*.py prints and bench/run_all.py reads back:

    name  measured  [target T]  met|MISSED

(no verdict where the target is only information). One definition for both sides.
"""

from __future__ import annotations

import re
from typing import Iterable, Sequence

LINE = re.compile(r'^(?P<name>.+?)\s{2,}(?P<figure>.+?)\s+\[target (?P<target>[^\]]*)\](?:\s+(?P<verdict>met|MISSED))?\s*$')


def format_figures(rows: Sequence[tuple]) -> str:
    """rows of (name, measured, target, ok): ok True (met), False (MISSED) or None (information)."""
    width = max((len(r[0]) for r in rows), default=0)
    return '\n'.join(f'{name:<{width}}  {figure}  [target {target}]' + ('' if ok is None else '  met' if ok else '  MISSED')
                     for name, figure, target, ok in rows)


def print_figures(rows: Sequence[tuple]) -> None:
    print()
    print(format_figures(rows))


def parse_figures(text: str) -> list[tuple[str, str, str, str]]:
    """(name, measured, target, verdict) of each figure line in a benchmark's output."""
    return [(m['name'].strip(), m['figure'].strip(), m['target'], m['verdict'] or '')
            for m in map(LINE.match, text.splitlines()) if m]


def markdown(rows: Iterable[Sequence[str]]) -> str:
    """A table of (benchmark, name, measured, target, verdict) rows, `|` escaped."""
    cells = ['| ' + ' | '.join(cell.replace('|', '\\|') for cell in row) + ' |' for row in rows]
    return '\n'.join(['| benchmark | figure | measured | target | |', '|---|---|---|---|---|', *cells])
