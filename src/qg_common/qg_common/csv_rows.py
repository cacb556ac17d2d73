"""The rows of a small CSV table file with ``#`` comments and a fixed header (no rclpy).

The friction-table file, the step-injection table file and the learned-correction file share
this layout: lines starting with ``#`` and blank lines are ignored (a tool puts its provenance
there), the first other line is the header, then one row per line with as many cells as the
header. ``write_rows`` writes one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator, List, Sequence, Tuple, Type

__all__ = ['data_rows', 'write_rows']


def data_rows(path: Path, text: str, header: str,
              error: Type[Exception]) -> Iterator[Tuple[int, List[str], str]]:
    """(line number, cells, line) of every data row after ``header``; ``error(message)`` (one
    line naming the file and the line) for a wrong header, a wrong cell count or no header."""
    expected = header.split(',')
    header_seen = False
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        cells = [c.strip() for c in line.split(',')]
        if not header_seen:
            if cells != expected:
                raise error(f'{path}: line {number}: header must be "{header}", got "{line}"')
            header_seen = True
            continue
        if len(cells) != len(expected):
            raise error(f'{path}: line {number}: expected {len(expected)} columns, '
                        f'got {len(cells)}')
        yield number, cells, line
    if not header_seen:
        raise error(f'{path}: no header "{header}"')


def write_rows(path: Path, header: str, rows: Iterable[str],
               comments: Sequence[str] = ()) -> Path:
    """Write ``comments`` as ``#`` lines (each line of each), ``header``, then ``rows`` (the
    data lines, formatted by the caller at full precision); returns ``path``."""
    path = Path(path)
    lines = [f'# {c}' for text in comments for c in str(text).splitlines()]
    lines.append(header)
    lines += list(rows)
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path
