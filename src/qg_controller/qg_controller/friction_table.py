"""Data-based rolling-friction model of ref. [6] (Fig. 5): friction torque vs displacement.

The table holds the friction torque T_rf [N m] against the displacement d [m] from the last
velocity reversal of the REFERENCE, for a reversal to positive velocity: it goes from -Tc at
d = 0 to +Tc at the end of the pre-rolling region (10 um in the paper, 0.1 um resolution).
Between points it is interpolated linearly; beyond its end it holds the last value (the rolling
region), before its first point the first value. For a reversal to negative velocity
(direction -1) the torque is the mirror image, minus the table value.

Sign convention: the friction opposes motion, J theta'' + D theta' = K_T i - T_rf, so the
compensation current is +T_rf_hat / K_T.

File formats read by ``load_table`` (chosen by the file extension):

* CSV (``.csv``, ``.txt``): lines starting with ``#`` and blank lines are ignored; the first
  other line is the header ``displacement_m,torque_nm``; then one ``d,T`` pair per line::

      # measured 2024-05-02, x axis
      displacement_m,torque_nm
      0.0,-3.4
      1.0e-7,-3.33
      ...

* YAML (``.yaml``, ``.yml``): a mapping with two equally long lists of numbers::

      displacement_m: [0.0, 1.0e-7, ...]
      torque_nm: [-3.4, -3.33, ...]

The displacement must start at >= 0 and increase strictly; every value must be finite; at
least two points. Any problem raises FrictionTableError with a one-line message.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from pathlib import Path
from typing import List, Sequence, Union

from qg_plant_sim.scenario import FrictionParams, Scenario

__all__ = ['FrictionTableError', 'FrictionTable', 'load_table', 'save_csv',
           'table_from_friction_model', 'from_scenario', 'CSV_HEADER']

CSV_HEADER = 'displacement_m,torque_nm'
PathLike = Union[str, Path]


class FrictionTableError(ValueError):
    """A friction table (or its file) is invalid; the message is one line."""


class FrictionTable:
    """Friction torque [N m] vs displacement [m] from the last reversal (reversal to +x).

    Lookups are plain Python (bisect + one linear interpolation), for the 1 kHz loop.
    """

    __slots__ = ('_d', '_t', '_last_index')

    def __init__(self, displacement_m: Sequence[float], torque_nm: Sequence[float]) -> None:
        try:
            d = [float(v) for v in displacement_m]
            t = [float(v) for v in torque_nm]
        except (TypeError, ValueError):
            raise FrictionTableError('friction table: values must be numbers') from None
        if len(d) != len(t):
            raise FrictionTableError(f'friction table: {len(d)} displacements but {len(t)} torques')
        if len(d) < 2:
            raise FrictionTableError(f'friction table: needs at least 2 points, got {len(d)}')
        for name, values in (('displacement_m', d), ('torque_nm', t)):
            for i, v in enumerate(values):
                if not math.isfinite(v):
                    raise FrictionTableError(f'friction table: {name}[{i}] is not finite ({v!r})')
        if d[0] < 0.0:
            raise FrictionTableError(f'friction table: displacement_m must start at >= 0, got {d[0]!r}')
        for i in range(1, len(d)):
            if not d[i] > d[i - 1]:
                raise FrictionTableError(
                    f'friction table: displacement_m must increase strictly '
                    f'(point {i}: {d[i]!r} after {d[i - 1]!r})')
        self._d = d
        self._t = t
        self._last_index = len(d) - 1

    @property
    def displacement_m(self) -> List[float]:
        """The grid [m] (a copy)."""
        return list(self._d)

    @property
    def values_nm(self) -> List[float]:
        """The torques [N m] at the grid points, reversal to +x (a copy)."""
        return list(self._t)

    def __len__(self) -> int:
        return len(self._d)

    def branch_nm(self, displacement_m: float) -> float:
        """Table torque [N m] at displacement d [m] for a reversal to positive velocity."""
        d = self._d
        if displacement_m <= d[0]:
            return self._t[0]
        last = self._last_index
        if displacement_m >= d[last]:
            return self._t[last]
        i = bisect_right(d, displacement_m)  # d[i-1] <= x < d[i]
        d0 = d[i - 1]
        t0 = self._t[i - 1]
        return t0 + (self._t[i] - t0) * (displacement_m - d0) / (d[i] - d0)

    def torque_nm(self, displacement_m: float, direction: int) -> float:
        """Estimated friction T_rf_hat [N m] at displacement d >= 0 [m] after a reversal of
        ``direction`` (+1: to positive velocity, the table; -1: its mirror, minus the table)."""
        value = self.branch_nm(displacement_m)
        return value if direction > 0 else -value

    def __repr__(self) -> str:
        return (f'FrictionTable({len(self._d)} points, {self._d[0]:.3g}..{self._d[-1]:.3g} m, '
                f'{self._t[0]:.4g}..{self._t[-1]:.4g} Nm)')


def table_from_friction_model(friction_params: FrictionParams, resolution_m: float) -> FrictionTable:
    """The table of the nominal friction model: points every resolution_m [m] over
    0..d_pr (d_pr itself always included), torque from the reversal branch of qg_plant_sim."""
    from qg_plant_sim.friction import reversal_branch_torque_nm  # the plant's model: one formula

    width = friction_params.pre_rolling_displacement_m
    if not (math.isfinite(resolution_m) and resolution_m > 0.0):
        raise FrictionTableError(f'friction table: resolution must be finite and > 0, got {resolution_m!r}')
    if resolution_m > width:
        raise FrictionTableError(f'friction table: resolution {resolution_m!r} m exceeds the '
                                 f'pre-rolling width {width!r} m')
    count = int(math.floor(width / resolution_m + 1e-9))
    grid = [i * resolution_m for i in range(count + 1)]
    if width - grid[-1] > 1e-6 * resolution_m:
        grid.append(width)
    else:
        grid[-1] = width
    torque = [float(reversal_branch_torque_nm(d, friction_params.coulomb_torque_nm, width,
                                              friction_params.shape_exponent)) for d in grid]
    return FrictionTable(grid, torque)


def _read_csv(path: Path, text: str) -> FrictionTable:
    header_seen = False
    d: List[float] = []
    t: List[float] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        cells = [c.strip() for c in line.split(',')]
        if not header_seen:
            if cells != CSV_HEADER.split(','):
                raise FrictionTableError(f'{path}: line {number}: header must be '
                                         f'"{CSV_HEADER}", got "{line}"')
            header_seen = True
            continue
        if len(cells) != 2:
            raise FrictionTableError(f'{path}: line {number}: expected 2 columns, got {len(cells)}')
        try:
            d.append(float(cells[0]))
            t.append(float(cells[1]))
        except ValueError:
            raise FrictionTableError(f'{path}: line {number}: not a number: "{line}"') from None
    if not header_seen:
        raise FrictionTableError(f'{path}: no header "{CSV_HEADER}"')
    return _checked(path, d, t)


def _read_yaml(path: Path, text: str) -> FrictionTable:
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise FrictionTableError(f'{path}: not valid YAML ({exc.__class__.__name__})') from None
    if not isinstance(data, dict):
        raise FrictionTableError(f'{path}: a YAML friction table must be a mapping')
    for key in ('displacement_m', 'torque_nm'):
        if key not in data:
            raise FrictionTableError(f'{path}: missing "{key}"')
        values = data[key]
        if not isinstance(values, list) or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) for v in values):
            raise FrictionTableError(f'{path}: "{key}" must be a list of numbers')
    return _checked(path, data['displacement_m'], data['torque_nm'])


def _checked(path: Path, d: Sequence[float], t: Sequence[float]) -> FrictionTable:
    try:
        return FrictionTable(d, t)
    except FrictionTableError as exc:
        # Name the file; drop the generic prefix.
        raise FrictionTableError(f'{path}: {str(exc).replace("friction table: ", "")}') from None


def load_table(path: PathLike) -> FrictionTable:
    """Read a friction table from a CSV or YAML file (formats in the module docstring)."""
    resolved = Path(path)
    suffix = resolved.suffix.lower()
    if suffix not in ('.csv', '.txt', '.yaml', '.yml'):
        raise FrictionTableError(f'{resolved}: unknown friction table format "{suffix}" '
                                 '(use .csv or .yaml)')
    try:
        text = resolved.read_text(encoding='utf-8')
    except OSError as exc:
        raise FrictionTableError(f'cannot read friction table {resolved}: '
                                 f'{exc.strerror or exc}') from None
    except UnicodeDecodeError:
        raise FrictionTableError(f'{resolved}: not a UTF-8 text file') from None
    if suffix in ('.yaml', '.yml'):
        return _read_yaml(resolved, text)
    return _read_csv(resolved, text)


def save_csv(table: FrictionTable, path: PathLike) -> None:
    """Write the table as CSV (full float precision), readable by ``load_table``."""
    lines = ['# friction torque [N m] vs displacement [m] from the last reversal, reversal to +x',
             CSV_HEADER]
    lines += [f'{d!r},{t!r}' for d, t in zip(table.displacement_m, table.values_nm)]
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')


def from_scenario(scenario: Scenario) -> FrictionTable:
    """The scenario's table: its ``controller.friction_table_file`` if set, else the nominal
    friction model sampled at ``controller.friction_table_resolution_m``."""
    ctrl = scenario.controller
    if ctrl.friction_table_file:
        return load_table(ctrl.friction_table_file)
    return table_from_friction_model(scenario.friction_model, ctrl.friction_table_resolution_m)
