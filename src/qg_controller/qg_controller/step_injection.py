"""The injected step of Section IV (Fig. 7): a current step of size g_s at tau_s after a reversal.

tau [s] is the time since the last reversal of the reference; d the reversal's direction (the
sign of the reference velocity after it). g_s is the paper's signed size for that
direction: at the paper's reversal (t = 0.5 s, d = -1) the inverse response is positive, a
positive current step gives e_us <= 0 (eq. 9), and g_s > 0 (0.1379 A at tau_s = 9 ms in the
paper's simulation). tau_s is meant to lie on the Ts grid (1 ns slack).

Two waveforms, for a motion with many reversals:

* ``square`` (default): at tau_s after a reversal of direction d the injected current switches
  to -d g_s(d) / 2 and holds through the next reversal until that one's tau_s. Each switch is
  then a step of size (g_s(+) + g_s(-)) / 2 in the direction the paper asks for, which is the
  paper's step when both directions have the same size, and no other step is ever added: the
  superposition of eq. (4) holds at every reversal (the level held in between is a constant
  input disturbance, which the PID's integrator rejects). With an injection for one direction
  only there is no second level, and that direction gets the plain ``step``.
* ``step``: Fig. 7 literally, -d g_s from tau_s until the next reversal, then 0. Exact for a
  single reversal; in a repetitive motion the release at the next reversal is one more step,
  at tau = 0, which enlarges that reversal's glitch (measured: +19 % on the default scenario).

**A table over the reversal's acceleration** (``StepInjectionTable``), as industrial quadrant
compensations adapt their pulse to the acceleration at the quadrant (a characteristic over
acceleration): per direction, points (a [m/s^2], tau_s [s], g_s [A]); at a reversal of
acceleration a both tau_s and g_s are interpolated linearly in a between the two neighbouring
points and held at the table's ends. The controller evaluates it at each reversal from the
reference's acceleration there (qg_controller.reference: ``reversal_acceleration_mps2``) and
applies the result exactly as a fixed StepInjectionSet (``injections_at``); an interpolated
tau_s between samples takes effect at the first sample at or after it. A direction without
points has no injection. The file (``load_step_injection_table``, ``save_step_injection_table``)
is CSV: ``#`` lines and blank lines ignored (provenance), the header
``direction,acceleration_m_s2,tau_s,g_s_a``, then one point per line, direction +1 or -1 (the
sign of the velocity after the reversal), acceleration > 0 [m/s^2], tau_s >= 0 [s], g_s [A] in
the paper's sign for that direction (as the fixed step)::

    # tuned by scripts/circle_test.py from the conventional runs, R = 25 mm
    direction,acceleration_m_s2,tau_s,g_s_a
    -1,0.0444444,0.016,0.0971
    -1,0.1,0.012,0.1402
    +1,0.0444444,0.016,0.0975
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple, Union

from qg_common.csv_rows import data_rows, write_rows
from qg_common.text_file import read_text

from .errors import StepInjectionError

__all__ = ['StepInjectionError', 'StepInjection', 'StepInjectionSet', 'validate_step_injection',
           'TIME_TOLERANCE_S', 'WAVEFORMS', 'StepInjectionTable', 'TABLE_CSV_HEADER',
           'load_step_injection_table', 'save_step_injection_table']

WAVEFORMS = ('square', 'step')

TIME_TOLERANCE_S = 1e-9


def validate_step_injection(tau_s: float, g_s_a: float, current_limit_a: float,
                            limit_name: str = 'the current limit') -> Optional[str]:
    """None when (tau_s [s], g_s [A]) is usable under current_limit_a [A], else the reason
    (``limit_name``: what the bound is, in the reason)."""
    for name, value in (('tau_s', tau_s), ('g_s', g_s_a)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'{name} must be a number, got {value!r}'
        if not math.isfinite(value):
            return f'{name} must be finite, got {value!r}'
    if tau_s < 0.0:
        return f'tau_s must be >= 0 s, got {tau_s!r}'
    if abs(g_s_a) > current_limit_a:
        return f'|g_s| = {abs(g_s_a):.6g} A exceeds {limit_name} {current_limit_a:.6g} A'
    return None


@dataclass(frozen=True)
class StepInjection:
    """tau_s [s] >= 0 after the reversal, g_s_a [A] signed as in the module docstring."""

    tau_s: float
    g_s_a: float

    def __post_init__(self) -> None:
        reason = validate_step_injection(self.tau_s, self.g_s_a, math.inf)
        if reason is not None:
            raise StepInjectionError(reason)

    def current_a(self, time_since_reversal_s: float, direction: int) -> float:
        """Injected current [A] at tau [s] after a reversal of ``direction`` (+1 / -1)."""
        if time_since_reversal_s >= self.tau_s - TIME_TOLERANCE_S:
            return -self.g_s_a if direction > 0 else self.g_s_a
        return 0.0


@dataclass(frozen=True)
class StepInjectionSet:
    """One optional injection per reversal direction (None: no injection for that direction)."""

    to_positive: Optional[StepInjection] = None
    to_negative: Optional[StepInjection] = None

    def for_direction(self, direction: int) -> Optional[StepInjection]:
        return self.to_positive if direction > 0 else self.to_negative

    def with_direction(self, direction: int, injection: Optional[StepInjection]) -> 'StepInjectionSet':
        """A copy with the injection of ``direction`` replaced."""
        if direction > 0:
            return StepInjectionSet(injection, self.to_negative)
        return StepInjectionSet(self.to_positive, injection)

    def current_a(self, time_since_reversal_s: float, direction: int,
                  waveform: str = 'square', after_start: bool = False) -> float:
        """Injected current [A] at tau [s] after a reversal of ``direction`` (+1 / -1).

        after_start: the last "reversal" is the start of motion, so no earlier level is held.
        """
        injection = self.to_positive if direction > 0 else self.to_negative
        previous = self.to_negative if direction > 0 else self.to_positive
        # A square wave needs both levels; with one direction only, that one is a plain step.
        square = waveform == 'square' and injection is not None and previous is not None
        if injection is not None and time_since_reversal_s >= injection.tau_s - TIME_TOLERANCE_S:
            size = 0.5 * injection.g_s_a if square else injection.g_s_a
            return -size if direction > 0 else size
        if not square or after_start:
            return 0.0
        # The level of the previous reversal (direction -d) holds until this one's tau_s.
        return 0.5 * previous.g_s_a if direction > 0 else -0.5 * previous.g_s_a


@dataclass(frozen=True)
class TunedStepInjection:
    """A step injection for one reversal direction with how it was obtained (what
    /step_injection carries): direction +1 / -1, the step, and the tuner's report."""

    direction: int
    injection: StepInjection
    relaxed: bool = False
    method: str = 'manual'
    predicted_error_min_m: float = math.nan   # min of e_p of eq. (4) [m]; NaN: not predicted
    predicted_error_max_m: float = math.nan   # max of e_p of eq. (4) [m]; NaN: not predicted

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise StepInjectionError(f'reversal direction must be +1 or -1, got {self.direction!r}')


TABLE_CSV_HEADER = 'direction,acceleration_m_s2,tau_s,g_s_a'
TablePoint = Tuple[float, float, float]          # (acceleration [m/s^2], tau_s [s], g_s [A])


def _checked_points(direction: int, points: Iterable[Sequence[float]],
                    current_limit_a: float) -> Tuple[TablePoint, ...]:
    name = 'to_positive' if direction > 0 else 'to_negative'
    rows: List[TablePoint] = []
    for point in points:
        try:
            a, tau_s, g_s = point
        except (TypeError, ValueError):
            raise StepInjectionError(f'{name}: a point is (acceleration_m_s2, tau_s, g_s_a), '
                                     f'got {point!r}') from None
        if isinstance(a, bool) or not isinstance(a, (int, float)) \
                or not (math.isfinite(a) and a > 0.0):
            raise StepInjectionError(f'{name}: acceleration must be finite and > 0 m/s^2, '
                                     f'got {a!r}')
        reason = validate_step_injection(tau_s, g_s, current_limit_a)
        if reason is not None:
            raise StepInjectionError(f'{name} at {a:.6g} m/s^2: {reason}')
        rows.append((float(a), float(tau_s), float(g_s)))
    rows.sort()
    for (a0, _, _), (a1, _, _) in zip(rows, rows[1:]):
        if a1 == a0:
            raise StepInjectionError(f'{name}: two points at {a0:.6g} m/s^2')
    return tuple(rows)


class StepInjectionTable:
    """(tau_s, g_s) per reversal direction over the reversal's acceleration (module docstring).

    to_positive / to_negative: points (acceleration_m_s2 > 0, tau_s >= 0, g_s_a), any order,
    distinct accelerations; at least one point in all. current_limit_a: |g_s| above it is
    refused (the controller checks its own limit again). Immutable; raises StepInjectionError.
    """

    __slots__ = ('_points', '_a')

    def __init__(self, to_positive: Iterable[Sequence[float]] = (),
                 to_negative: Iterable[Sequence[float]] = (),
                 current_limit_a: float = math.inf) -> None:
        self._points: Dict[int, Tuple[TablePoint, ...]] = {
            1: _checked_points(1, to_positive, current_limit_a),
            -1: _checked_points(-1, to_negative, current_limit_a)}
        if not (self._points[1] or self._points[-1]):
            raise StepInjectionError('a step-injection table needs at least one point')
        self._a = {d: [p[0] for p in pts] for d, pts in self._points.items()}

    def points(self, direction: int) -> Tuple[TablePoint, ...]:
        """The points of one direction, by increasing acceleration."""
        return self._points[1 if direction > 0 else -1]

    def rows(self) -> List[Tuple[int, float, float, float]]:
        """(direction, acceleration, tau_s, g_s) of every point: -1 first, by acceleration."""
        return [(d,) + p for d in (-1, 1) for p in self._points[d]]

    def check(self, current_limit_a: float, limit_name: str = 'the current limit') -> Optional[str]:
        """None when every g_s is within current_limit_a [A], else the reason."""
        for d, a, tau_s, g_s in self.rows():
            reason = validate_step_injection(tau_s, g_s, current_limit_a, limit_name)
            if reason is not None:
                return f'{"to_positive" if d > 0 else "to_negative"} at {a:.6g} m/s^2: {reason}'
        return None

    def injection(self, direction: int, acceleration_mps2: float) -> Optional[StepInjection]:
        """The step for a reversal of ``direction`` at |a| = acceleration_mps2 [m/s^2]: linear
        in a between points, held beyond the ends; None when the direction has no point."""
        d = 1 if direction > 0 else -1
        points = self._points[d]
        if not points:
            return None
        a = abs(acceleration_mps2)
        i = bisect_right(self._a[d], a)
        if i == 0:
            return StepInjection(points[0][1], points[0][2])
        if i == len(points):
            return StepInjection(points[-1][1], points[-1][2])
        (a0, tau0, g0), (a1, tau1, g1) = points[i - 1], points[i]
        w = (a - a0) / (a1 - a0)
        return StepInjection(tau0 + w * (tau1 - tau0), g0 + w * (g1 - g0))

    def injections_at(self, acceleration_mps2: float) -> StepInjectionSet:
        """Both directions at one acceleration, as the controller applies them."""
        return StepInjectionSet(self.injection(1, acceleration_mps2),
                                self.injection(-1, acceleration_mps2))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, StepInjectionTable) and self._points == other._points

    def __hash__(self) -> int:
        return hash(tuple(self.rows()))

    def __repr__(self) -> str:
        return (f'StepInjectionTable(to_positive={list(self._points[1])!r}, '
                f'to_negative={list(self._points[-1])!r})')


PathLike = Union[str, Path]


def load_step_injection_table(path: PathLike) -> StepInjectionTable:
    """Read a table file (CSV, module docstring); StepInjectionError with the file and line."""
    path = Path(path)
    text = read_text(path, 'step-injection table', StepInjectionError)
    points: Dict[int, List[TablePoint]] = {1: [], -1: []}
    for number, cells, line in data_rows(path, text, TABLE_CSV_HEADER, StepInjectionError):
        try:
            direction = int(cells[0])
            a, tau_s, g_s = (float(c) for c in cells[1:])
        except ValueError:
            raise StepInjectionError(f'{path}: line {number}: not a number: "{line}"') from None
        if direction not in (1, -1):
            raise StepInjectionError(f'{path}: line {number}: direction must be +1 or -1, '
                                     f'got {cells[0]}')
        points[direction].append((a, tau_s, g_s))
    try:
        return StepInjectionTable(points[1], points[-1])
    except StepInjectionError as exc:
        raise StepInjectionError(f'{path}: {exc}') from None


def save_step_injection_table(path: PathLike, table: StepInjectionTable,
                              comments: Sequence[str] = ()) -> Path:
    """Write a table file (CSV, full float precision); comments become ``#`` lines."""
    return write_rows(path, TABLE_CSV_HEADER, (f'{d:+d},{a!r},{tau_s!r},{g_s!r}'
                                               for d, a, tau_s, g_s in table.rows()), comments)
