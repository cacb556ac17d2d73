"""A drive's CSV trace as an AxisRecording (no rclpy).

Drive tools (servo-drive scopes and traces, CNC oscilloscopes, a logger's export) write one
row per sample with columns such as time, position setpoint (the reference), actual position,
following error and current, often with a header row, units in the header ("Position [mm]"),
a few lines of preamble before it, ';' or tab separators and sometimes a decimal comma. Two
readers take all of these: ``read_csv_trace`` the tracking of a motion (time, reference, and
error or position: what the tuner needs), ``read_csv_motion`` the motion and its current (time,
commanded current, encoder position: what the friction identification needs).

* the separator is sniffed (',' ';' tab or spaces) unless ``delimiter`` is given; with ';' or
  tab a decimal comma ("1,25") is read as a decimal point unless ``decimal`` says otherwise;
* preamble lines (text, comments starting with '#') before the first row of numbers are
  skipped; the last of them with as many cells as the data is the header row; comment lines
  and blank lines among the data are skipped too;
* columns are found by name in the header (case-insensitive, units in [..] or (..) ignored:
  time / t / timestamp; reference / r / setpoint / command / target; position / x / actual /
  feedback; error / e / following error / tracking error; current / i / iq / torque current /
  command current), or given as a header name or a 0-based index (``CsvColumns.time`` ...),
  which a file without a header needs (a motion trace without a header: time, current and
  position in that order);
* units in the header ("[mm]", "(um)", "[ms]", "[mA]", "[counts]" is not a unit) set the scale
  unless a scale is given; otherwise metres, seconds and amperes.

Sign convention: e = r - x. A trace with both the position and the error keeps the error as
recorded (error_sign -1 for a drive whose following error is x - r) and reports how it compares
with r - x. Every problem is a one-line TraceError naming the file.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from .axis_recording import AxisRecording
from .errors import TraceError

__all__ = ['CsvColumns', 'read_csv_trace', 'read_csv_motion', 'looks_like_csv', 'UNIT_SCALES',
           'CURRENT_UNIT_SCALES', 'parse_scale']

UNIT_SCALES = {
    'm': 1.0, 'mm': 1e-3, 'um': 1e-6, 'µm': 1e-6, 'μm': 1e-6, 'nm': 1e-9, 'pm': 1e-12,
    'in': 0.0254, 'inch': 0.0254,
    's': 1.0, 'sec': 1.0, 'ms': 1e-3, 'us': 1e-6, 'µs': 1e-6, 'μs': 1e-6, 'ns': 1e-9,
}
_TIME_UNITS = {'s', 'sec', 'ms', 'us', 'µs', 'μs', 'ns'}
CURRENT_UNIT_SCALES = {'a': 1.0, 'ma': 1e-3}     # amperes per unit (keys lower case)
_BASE_UNITS = {'time': 'seconds', 'length': 'metres', 'current': 'amperes'}
_SYNONYMS = {
    'time': ('time', 't', 'timestamp', 'time_s', 'zeit', 'sample_time', 't_s', 'stamp'),
    'reference': ('reference', 'r', 'ref', 'reference_m', 'setpoint', 'set_point',
                  'position_setpoint', 'setpoint_position', 'position_reference', 'command',
                  'position_command', 'commanded_position', 'target', 'target_position',
                  'demand', 'sollwert', 'nominal_position'),
    'position': ('position', 'x', 'position_m', 'actual', 'actual_position', 'position_actual',
                 'feedback', 'position_feedback', 'measured', 'measured_position', 'encoder',
                 'istwert', 'pos', 'x_m', 'encoder_m', 'x_encoder'),
    'error': ('error', 'e', 'error_m', 'following_error', 'tracking_error', 'position_error',
              'lag', 'contouring_error', 'schleppfehler', 'deviation'),
    # The commanded current (held over the period after its sample), not a measured one.
    'current': ('current', 'current_a', 'i', 'i_a', 'current_command', 'current_total_a', 'iq',
                'i_q', 'iq_a', 'torque_current', 'command_current', 'commanded_current',
                'current_setpoint', 'iq_command', 'iq_setpoint', 'iq_reference', 'strom'),
}
# A motion trace without a header row: its first three columns.
_MOTION_ORDER = ('time', 'current', 'position')
_MOTION_OPTION = '--csv-columns TIME,CURRENT,POSITION'
_MAX_MAGNITUDE = 1e100    # beyond any time [s], length [m] or current [A] in a trace
_UNIT_IN_NAME = re.compile(r'^(.*?)[\s_]*[\[(]\s*([^\])]*?)\s*[\])]\s*$')


def parse_scale(text: Union[str, float, None], what: str = 'scale') -> Optional[float]:
    """A scale option: a number (metres or seconds per unit) or a unit name ('mm', 'ms')."""
    if text is None:
        return None
    if isinstance(text, (int, float)):
        value = float(text)
    else:
        key = str(text).strip()
        if key.lower() in UNIT_SCALES or key in UNIT_SCALES:
            return UNIT_SCALES.get(key, UNIT_SCALES.get(key.lower()))
        try:
            value = float(key)
        except ValueError:
            raise TraceError(f'{what} "{text}" is neither a number nor a unit '
                             f'({", ".join(sorted(UNIT_SCALES))})') from None
    if not (np.isfinite(value) and value > 0.0):
        raise TraceError(f'{what} must be a finite number > 0, got {text!r}')
    return value


@dataclass(frozen=True)
class CsvColumns:
    """Which columns to read (header name or 0-based index; None: found by name) and how.

    Scales: metres (seconds for time, amperes for the current) per unit of the column; None:
    from the header's unit, else 1. error_sign: -1 when the file's error is x - r.
    """

    time: Optional[str] = None
    reference: Optional[str] = None
    position: Optional[str] = None
    error: Optional[str] = None
    current: Optional[str] = None
    delimiter: Optional[str] = None
    decimal: Optional[str] = None
    skip_rows: int = 0
    time_scale: Optional[float] = None
    reference_scale: Optional[float] = None
    position_scale: Optional[float] = None
    error_scale: Optional[float] = None
    current_scale: Optional[float] = None
    error_sign: float = 1.0


def looks_like_csv(path: Path) -> bool:
    return path.suffix.lower() in ('.csv', '.tsv', '.txt', '.dat') and not path.is_dir()


def _split_unit(name: str) -> Tuple[str, Optional[str]]:
    match = _UNIT_IN_NAME.match(name.strip())
    if match:
        return match.group(1).strip(), match.group(2).strip()
    return name.strip(), None


def _normal(name: str) -> str:
    base, _ = _split_unit(name)
    return re.sub(r'[\s\-.]+', '_', base.strip().lower()).strip('_')


def _sniff_delimiter(lines: Sequence[str]) -> str:
    sample = [line for line in lines if line.strip() and not line.lstrip().startswith('#')][-20:]
    for candidate in (';', '\t', ','):
        counts = {line.count(candidate) for line in sample}
        if len(counts) == 1 and counts.pop() > 0:
            return candidate
    return ' '


def _number(cell: str, decimal: str) -> float:
    text = cell.strip().strip('"')
    if decimal == ',':
        text = text.replace('.', '').replace(',', '.') if text.count(',') == 1 and \
            text.count('.') >= 1 else text.replace(',', '.')
    return float(text)


def _rows(text: str, delimiter: str) -> List[List[str]]:
    if delimiter == ' ':
        return [line.split() for line in text.splitlines()]
    return list(csv.reader(io.StringIO(text), delimiter=delimiter))


def _is_number(cell: str, decimal: str) -> bool:
    try:
        _number(cell, decimal)
    except ValueError:
        return False
    return True


def _first_bad_cell(row: List[str], decimal: str) -> Optional[str]:
    """The first cell of ``row`` that is neither empty nor a number (None: there is none)."""
    return next((c.strip() for c in row if c.strip() and not _is_number(c, decimal)), None)


def _is_numeric_row(row: List[str], decimal: str) -> bool:
    return any(c.strip() for c in row) and _first_bad_cell(row, decimal) is None


def _is_comment(row: List[str]) -> bool:
    cells = [c for c in row if c.strip()]
    return bool(cells) and cells[0].lstrip().startswith('#')


def _pick(header: Optional[List[str]], given: Optional[str], role: str, n_columns: int,
          where: str) -> Optional[int]:
    """Column index of a role: the given name or index, else a synonym in the header; a header
    name beyond the columns of the data rows is refused."""
    index = _pick_in_header(header, given, role, n_columns, where)
    if index is not None and index >= n_columns:
        raise TraceError(f'{where}: the {role} column "{header[index].strip()}" is column '
                         f'{index + 1} of the header, but the data rows have {n_columns}')
    return index


def _pick_in_header(header: Optional[List[str]], given: Optional[str], role: str,
                    n_columns: int, where: str) -> Optional[int]:
    if given is not None:
        text = str(given).strip()
        if text.lstrip('-').isdigit():
            index = int(text)
            if not 0 <= index < n_columns:
                raise TraceError(f'{where}: column {index} for the {role} does not exist '
                                 f'({n_columns} columns)')
            return index
        if header is None:
            raise TraceError(f'{where}: no header row, so the {role} column must be a 0-based '
                             f'index, not "{text}"')
        names = [_normal(h) for h in header]
        wanted = _normal(text)
        exact = [i for i, h in enumerate(header) if h.strip() == text]
        if exact:
            return exact[0]
        if wanted in names:
            return names.index(wanted)
        raise TraceError(f'{where}: no column "{text}" for the {role} (columns: '
                         f'{", ".join(h.strip() for h in header)})')
    if header is None:
        return None
    names = [_normal(h) for h in header]
    for synonym in _SYNONYMS[role]:
        if synonym in names:
            return names.index(synonym)
    return None


def _read_text(path: Path, where: str) -> str:
    """The file's text (UTF-8, else Latin-1). Raises TraceError if missing, unreadable or binary."""
    if not path.exists():
        raise TraceError(f'{where}: no such file')
    try:
        raw = path.read_bytes()
    except PermissionError:
        raise TraceError(f'{where}: cannot read it (permission denied)') from None
    except OSError as exc:
        raise TraceError(f'{where}: cannot read it ({" ".join(str(exc).split())})') from None
    for encoding in ('utf-8-sig', 'latin-1'):
        try:
            text = raw.decode(encoding)
            break
        except UnicodeDecodeError:
            continue
    if '\x00' in text[:4096]:
        raise TraceError(f'{where}: not a text (CSV) file')
    return text


def _separators(text: str, lines: Sequence[str], columns: CsvColumns) -> Tuple[str, str]:
    """(delimiter, decimal): as given (names such as 'tab' allowed), else sniffed from the text."""
    delimiter = columns.delimiter
    if delimiter is not None:
        delimiter = {'tab': '\t', '\\t': '\t', 'space': ' ', 'semicolon': ';',
                     'comma': ','}.get(delimiter, delimiter)
    else:
        delimiter = _sniff_delimiter(lines)
    decimal = columns.decimal or (',' if delimiter in (';', '\t', ' ') and
                                  re.search(r'\d,\d', text) and not re.search(r'\d\.\d', text)
                                  else '.')
    return delimiter, decimal


def _header(preamble: Sequence[List[str]], n_columns: int) -> Optional[List[str]]:
    """The header: the last preamble row with enough cells (padded to n_columns), or None."""
    for row in reversed(preamble):
        if len([c for c in row if c.strip()]) >= min(n_columns, 2) and \
                not (row and row[0].lstrip().startswith('#') and len(row) < n_columns):
            header = [c.strip().lstrip('#').strip() for c in row]
            if len(header) < n_columns:
                header += [''] * (n_columns - len(header))
            return header
    return None


def _table(numbered_rows: List[Tuple[int, List[str]]], n_columns: int, decimal: str,
           where: str) -> np.ndarray:
    """The data rows, (file row number, cells) pairs, as floats (rows x n_columns, NaN for
    empty or missing cells)."""
    try:
        return np.array([[_number(c, decimal) if c.strip() else np.nan for c in row[:n_columns]]
                         + [np.nan] * (n_columns - len(row)) for _, row in numbered_rows],
                        dtype=float)
    except ValueError:
        number, bad = next((number, _first_bad_cell(row[:n_columns], decimal))
                           for number, row in numbered_rows
                           if _first_bad_cell(row[:n_columns], decimal) is not None)
        raise TraceError(f'{where}: row {number}: "{bad}" is not a number') from None


def _no_row_of_numbers(rows: List[List[str]], delimiter: str, decimal: str, where: str,
                       skip_rows: int) -> TraceError:
    """The error for a file without a row of numbers, naming the first cell that is not a
    number in the first row that holds any number (a data row with a bad cell)."""
    separators = (f'separator {delimiter!r}, decimal {decimal!r}; see --csv-delimiter, '
                  '--csv-decimal')
    for i, row in enumerate(rows):
        if any(c.strip() and _is_number(c, decimal) for c in row):
            return TraceError(f'{where}: row {skip_rows + i + 1}: '
                              f'"{_first_bad_cell(row, decimal)}" is not a number (no row of '
                              f'numbers with {separators})')
    return TraceError(f'{where}: not a CSV trace: no row of numbers ({separators})')


def _parsed(path: Path, columns: CsvColumns, where: str
            ) -> Tuple[np.ndarray, Optional[List[str]]]:
    """(the data rows as floats, the header row or None) of the file at ``path``."""
    text = _read_text(path, where)
    lines = text.splitlines()[columns.skip_rows:]
    if not any(line.strip() for line in lines):
        raise TraceError(f'{where}: empty CSV file')
    delimiter, decimal = _separators(text, lines, columns)
    rows = _rows('\n'.join(lines), delimiter)
    # The first numeric row starts the data; the row before it with enough cells is the header.
    first_data = next((i for i, row in enumerate(rows) if _is_numeric_row(row, decimal)), None)
    if first_data is None:
        raise _no_row_of_numbers(rows, delimiter, decimal, where, columns.skip_rows)
    numbered_rows = [(columns.skip_rows + first_data + 1 + i, row)
                     for i, row in enumerate(rows[first_data:])
                     if any(c.strip() for c in row) and not _is_comment(row)]
    n_columns = len(numbered_rows[0][1])
    return (_table(numbered_rows, n_columns, decimal, where),
            _header(rows[:first_data], n_columns))


def _columns_named(header: Optional[List[str]]) -> str:
    return ', '.join(h for h in header) if header else 'no header'


def _pick_columns(header: Optional[List[str]], columns: CsvColumns, n_columns: int, where: str,
                  no_time: bool) -> Dict[str, Optional[int]]:
    """Column index per role (time, reference, position, error); refuses a trace lacking one."""
    picks: Dict[str, Optional[int]] = {
        role: None if (role == 'time' and no_time) else
        _pick(header, getattr(columns, role), role, n_columns, where)
        for role in ('time', 'reference', 'position', 'error')}
    if picks['reference'] is None:
        raise TraceError(f'{where}: no reference column (columns: {_columns_named(header)}): '
                         'give --csv-reference-column')
    if picks['error'] is None and picks['position'] is None:
        raise TraceError(f'{where}: neither an error nor a position column: give '
                         '--csv-error-column or --csv-position-column')
    if picks['time'] is None and not no_time:
        raise TraceError(f'{where}: no time column: give --csv-time-column (or --csv-time-column '
                         'none with --sample-period-s)')
    return picks


def _pick_motion_columns(header: Optional[List[str]], columns: CsvColumns, n_columns: int,
                         where: str) -> Dict[str, Optional[int]]:
    """Column index per role (time, current, position): given, else by name in the header,
    else (no header) the first three columns in that order; refuses a trace lacking one."""
    picks: Dict[str, Optional[int]] = {}
    for place, role in enumerate(_MOTION_ORDER):
        index = _pick(header, getattr(columns, role), role, n_columns, where)
        if index is None and header is None:
            if place >= n_columns:
                raise TraceError(f'{where}: {n_columns} column(s) and no header row: the columns '
                                 f'must be {", ".join(_MOTION_ORDER)}, or give {_MOTION_OPTION}')
            index = place
        if index is None:
            raise TraceError(f'{where}: no {role} column in the header ({_columns_named(header)}); '
                             f'name it {" or ".join(_SYNONYMS[role][:3])}, or give '
                             f'{_MOTION_OPTION}')
        picks[role] = index
    return picks


def _column_scale(header: Optional[List[str]], index: Optional[int], role: str,
                  given: Optional[float], notes: List[str], where: str) -> float:
    """Metres (seconds for time, amperes for the current) per unit of a column: given, else
    the header's unit, else 1. An unknown unit appends a note; a unit of another kind (a time
    unit on a length, a length unit on the current, ...) raises."""
    if given is not None:
        return given
    if header is None or index is None:
        return 1.0
    _, unit = _split_unit(header[index])
    if unit is None:
        return 1.0
    key = unit.strip()
    wanted_kind = role if role in ('time', 'current') else 'length'
    value = UNIT_SCALES.get(key, UNIT_SCALES.get(key.lower()))
    kind = 'time' if key.lower() in _TIME_UNITS else 'length'
    if value is None and key.lower() in CURRENT_UNIT_SCALES:
        value, kind = CURRENT_UNIT_SCALES[key.lower()], 'current'
    if value is None:
        notes.append(f'column "{header[index]}": unit "{unit}" not known, taken as '
                     f'{_BASE_UNITS[wanted_kind]} (give a scale option)')
        return 1.0
    if kind != wanted_kind:
        raise TraceError(f'{where}: column "{header[index]}" for the {role} has the '
                         f'unit "{unit}"')
    return value


def _scaled_columns(table: np.ndarray, header: Optional[List[str]], picks: Dict[str, Optional[int]],
                    columns: CsvColumns, no_time: bool, notes: List[str], where: str
                    ) -> Dict[str, np.ndarray]:
    """{role: its column, scaled} for the roles picked (t [s] the row number when no_time;
    lengths [m], the current [A]); error_sign applied. Raises TraceError on an empty or
    non-finite cell in a column read, or a value beyond any a drive records."""
    scaled: Dict[str, np.ndarray] = {}
    if no_time:
        scaled['time'] = np.arange(table.shape[0], dtype=float)
    with np.errstate(over='ignore', invalid='ignore'):      # a huge cell: refused below
        for role, index in picks.items():
            if index is None:
                continue
            scaled[role] = table[:, index] * _column_scale(
                header, index, role, getattr(columns, f'{role}_scale'), notes, where)
    if 'error' in scaled:
        scaled['error'] = scaled['error'] * columns.error_sign
    for bad, what in ((lambda v: ~np.isfinite(v), 'an empty or non-finite cell'),
                      (lambda v: np.abs(v) > _MAX_MAGNITUDE,
                       f'a value beyond {_MAX_MAGNITUDE:g} (s, m, A)')):
        rows = np.zeros(table.shape[0], dtype=bool)
        for values in scaled.values():
            rows |= bad(values)
        if rows.any():
            raise TraceError(f'{where}: {int(rows.sum())} row(s) with {what} in the columns '
                             f'read (first: data row {int(np.argmax(rows)) + 1})')
    return scaled


def _checked_error(reference: np.ndarray, position: Optional[np.ndarray],
                   error: Optional[np.ndarray], notes: List[str]) -> np.ndarray:
    """e [m]: the error column, else r - x; a note when the column disagrees with r - x."""
    if error is None:
        notes.append('error formed as e = r - x from the reference and the position columns')
        return reference - position
    if position is not None:
        formed = reference - position
        scale_e = max(float(np.max(np.abs(error))), 1e-300)
        if np.max(np.abs(error - formed)) > 1e-3 * scale_e:
            if np.max(np.abs(error + formed)) <= 1e-3 * scale_e:
                notes.append('warning: the error column is x - r, not r - x: give --error-sign -1')
            else:
                notes.append('warning: the error column differs from reference - position by up '
                             f'to {np.max(np.abs(error - formed)) * 1e9:.3g} nm (the error column '
                             'is used)')
    return error


def _recording(where: str, header: Optional[List[str]], picks: Dict[str, Optional[int]],
               t: np.ndarray, no_time: bool, notes: List[str], **signals: np.ndarray
               ) -> AxisRecording:
    """The AxisRecording of the columns read: t from the first row, the columns named first
    in the notes."""
    named = ', '.join(f'{role} = "{header[i]}"' if header else f'{role} = column {i}'
                      for role, i in picks.items() if i is not None)
    notes.insert(0, f'CSV columns: {named}')
    t0 = float(t[0]) if t.size else 0.0
    return AxisRecording(t_s=t - t0, time_origin_s=t0,
                         time_source=('row number' if no_time else
                                      f'csv column "{header[picks["time"]]}"' if header
                                      else f'csv column {picks["time"]}'),
                         source=where, topic='', notes=tuple(notes), **signals)


def read_csv_trace(path: Union[str, Path], columns: Optional[CsvColumns] = None) -> AxisRecording:
    """The tracking of a CSV trace as an AxisRecording: t, reference_m, error_m and position_m
    where the file has it (module docstring). Raises TraceError."""
    path = Path(path)
    columns = columns or CsvColumns()
    where = str(path)
    table, header = _parsed(path, columns, where)
    no_time = columns.time is not None and str(columns.time).strip().lower() == 'none'
    picks = _pick_columns(header, columns, table.shape[1], where, no_time)
    notes: List[str] = []
    scaled = _scaled_columns(table, header, picks, columns, no_time, notes, where)
    error = _checked_error(scaled['reference'], scaled.get('position'), scaled.get('error'),
                           notes)
    return _recording(where, header, picks, scaled['time'], no_time, notes,
                      reference_m=scaled['reference'], error_m=error,
                      position_m=scaled.get('position'))


def read_csv_motion(path: Union[str, Path], columns: Optional[CsvColumns] = None) -> AxisRecording:
    """The motion of a CSV trace and the current that drove it, as an AxisRecording: t, the
    encoder position_m and the commanded current_total_a (held over the period after its row),
    one row per control period; reference and error columns are not read (module docstring).
    Raises TraceError."""
    path = Path(path)
    columns = columns or CsvColumns()
    where = str(path)
    table, header = _parsed(path, columns, where)
    picks = _pick_motion_columns(header, columns, table.shape[1], where)
    notes: List[str] = []
    scaled = _scaled_columns(table, header, picks, columns, False, notes, where)
    return _recording(where, header, picks, scaled['time'], False, notes,
                      position_m=scaled['position'], current_total_a=scaled['current'])
