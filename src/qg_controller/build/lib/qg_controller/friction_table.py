"""Data-based rolling-friction model of ref. [6] (Fig. 5): friction torque vs displacement.

The table holds the friction torque T_rf [N m] against the displacement d [m] from the last
velocity reversal of the REFERENCE, for a reversal to positive velocity: it goes from -Tc at
d = 0 to +Tc at the end of the pre-rolling region (10 um in the paper, 0.1 um resolution).
Between points it is interpolated linearly; beyond its end it holds the last value (the rolling
region), before its first point the first value. For a reversal to negative velocity
(direction -1) the torque is the mirror image, minus the table value.

Sign convention: the friction opposes motion, J theta'' + D theta' = K_T i - T_rf, so the
compensation current is +T_rf_hat / K_T.

The file format (CSV or YAML, with provenance comments) is ``qg_common.friction_table_file``;
the tools that write tables are elsewhere (the simulator's ``write_friction_table`` from a
plant model; ``qg_tuner.identify_cli`` from a recording of an axis): the controller only
reads a file.

The displacement must start at >= 0 and increase strictly; every value must be finite; at
least two points. Any problem raises FrictionTableError with a one-line message.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from pathlib import Path
from typing import List, Sequence, Union

from qg_common.friction_table_file import CSV_HEADER, FrictionTableFileError, read_table_file, write_table_csv
from qg_common.scenario import Scenario

from .errors import FrictionTableError

__all__ = ['FrictionTableError', 'FrictionTable', 'load_table', 'save_csv', 'from_scenario',
           'CSV_HEADER']

PathLike = Union[str, Path]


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


def _checked(path: Path, d: Sequence[float], t: Sequence[float]) -> FrictionTable:
    try:
        return FrictionTable(d, t)
    except FrictionTableError as exc:
        # Name the file; drop the generic prefix.
        raise FrictionTableError(f'{path}: {str(exc).replace("friction table: ", "")}') from None


def load_table(path: PathLike) -> FrictionTable:
    """Read a friction table from a CSV or YAML file (``qg_common.friction_table_file``)."""
    try:
        points = read_table_file(path)
    except FrictionTableFileError as exc:
        raise FrictionTableError(str(exc)) from None
    return _checked(Path(path), *points)


def save_csv(table: FrictionTable, path: PathLike, provenance: Sequence[str] = ()) -> None:
    """Write the table as CSV (full float precision), readable by ``load_table``."""
    write_table_csv(path, table.displacement_m, table.values_nm, provenance)


def from_scenario(scenario: Scenario) -> FrictionTable:
    """The scenario's table: the file named by ``controller.friction_table_file``."""
    path = scenario.controller.friction_table_file
    if not path:
        raise FrictionTableError(
            f'{scenario.source_path or "the scenario"}: controller.friction_table_file is empty; '
            'the controller needs a friction table file (identify one from a recording with '
            '"python -m qg_tuner.identify_cli", or write one from a simulator\'s model)')
    return load_table(path)
