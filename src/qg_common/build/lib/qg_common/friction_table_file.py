"""The friction-table file: friction torque against displacement from the last reversal.

One format read by the controller and written by every tool that makes a table (the plant's
model in ``qg_plant_sim``, an identification from a recording), so that the controller needs
neither. The table is for a reversal to positive velocity: from about -Tc at d = 0 to about
+Tc at the end of the pre-rolling region.

* CSV (``.csv``, ``.txt``): lines starting with ``#`` and blank lines are ignored (a tool puts
  its provenance there); the first other line is the header ``displacement_m,torque_nm``; then
  one ``d,T`` pair per line::

      # source: identified from bag run/identification, 2026-12-15
      displacement_m,torque_nm
      0.0,-3.4
      1e-07,-3.33
      ...

* YAML (``.yaml``, ``.yml``): a mapping with two equally long lists of numbers::

      displacement_m: [0.0, 1.0e-7, ...]
      torque_nm: [-3.4, -3.33, ...]

Only the file format is checked here (columns, numbers); the values are checked by the table
that uses them (``qg_controller.friction_table.FrictionTable``). Any problem raises
:class:`FrictionTableFileError` with a one-line message naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Sequence, Tuple, Union

from .csv_rows import data_rows
from .errors import QgError
from .text_file import read_text

__all__ = ['CSV_HEADER', 'FrictionTableFileError', 'read_table_file', 'write_table_csv']

CSV_HEADER = 'displacement_m,torque_nm'
PathLike = Union[str, Path]


class FrictionTableFileError(QgError, ValueError):
    """A friction-table file is missing, unreadable or not in the format; one line."""


def _read_csv(path: Path, text: str) -> Tuple[List[float], List[float]]:
    d: List[float] = []
    t: List[float] = []
    for number, cells, line in data_rows(path, text, CSV_HEADER, FrictionTableFileError):
        try:
            d.append(float(cells[0]))
            t.append(float(cells[1]))
        except ValueError:
            raise FrictionTableFileError(f'{path}: line {number}: not a number: "{line}"') from None
    return d, t


def _read_yaml(path: Path, text: str) -> Tuple[List[float], List[float]]:
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise FrictionTableFileError(f'{path}: not valid YAML ({exc.__class__.__name__})') from None
    if not isinstance(data, dict):
        raise FrictionTableFileError(f'{path}: a YAML friction table must be a mapping')
    for key in ('displacement_m', 'torque_nm'):
        if key not in data:
            raise FrictionTableFileError(f'{path}: missing "{key}"')
        values = data[key]
        if not isinstance(values, list) or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) for v in values):
            raise FrictionTableFileError(f'{path}: "{key}" must be a list of numbers')
    return [float(v) for v in data['displacement_m']], [float(v) for v in data['torque_nm']]


def read_table_file(path: PathLike) -> Tuple[List[float], List[float]]:
    """(displacement [m], torque [N m]) of a CSV or YAML friction-table file."""
    resolved = Path(path)
    suffix = resolved.suffix.lower()
    if suffix not in ('.csv', '.txt', '.yaml', '.yml'):
        raise FrictionTableFileError(f'{resolved}: unknown friction table format "{suffix}" '
                                     '(use .csv or .yaml)')
    text = read_text(resolved, 'friction table', FrictionTableFileError)
    if suffix in ('.yaml', '.yml'):
        return _read_yaml(resolved, text)
    return _read_csv(resolved, text)


def write_table_csv(path: PathLike, displacement_m: Sequence[float], torque_nm: Sequence[float],
                    provenance: Sequence[str] = ()) -> None:
    """Write a table as CSV at full float precision (``repr``: read back bit for bit).

    ``provenance``: lines for the header comment (source, motion, date, ...).
    """
    lines = [f'# {line}' for line in provenance]
    lines += ['# friction torque [N m] vs displacement [m] from the last reversal, reversal to +x',
              CSV_HEADER]
    lines += [f'{float(d)!r},{float(t)!r}' for d, t in zip(displacement_m, torque_nm)]
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')
