"""A correction current learned over repeats of a motion, added after each reversal (no rclpy).

Iterative learning control (the paper's refs. [8], [9]) for the reversals of a repetitive
motion: one waveform per reversal direction d, sampled on the controller's grid,
w_d[n] [A] at tau = n Ts after the reversal (n = 0 .. N-1), 0 after the last sample. It is
signed as the paper's g_s (qg_controller.step_injection): the current applied is -d w_d[n],
so that a positive w gives e_us <= 0 at the paper's reversal (d = -1) and the same shape
mirrored at the other; between two samples (a reversal between the controller's samples, on a
circle) the current is linear in tau, so that it keeps its time after the reversal whatever
the reversal's phase. The controller adds it in mode 'proposed', on top of the injected step,
at every reversal but the start of motion (it is learned on reversals); it is part of
``current_step_injection_a`` on /tracking_error, the current injected after the reversal.

``qg_tuner.learning`` learns it from recorded runs. The file (``load_learned_correction``,
``save_learned_correction``) is CSV: ``#`` lines and blank lines ignored (provenance), the header
``direction,tau_s,current_a``, then per direction +1 / -1 its samples at tau = 0, Ts, 2 Ts, ...
in order, tau_s [s], current_a [A] in the paper's sign::

    # learned by qg_tuner.learning, 3 rounds, from bags/proposed_learned_round_2
    direction,tau_s,current_a
    -1,0.0,0.0121
    -1,0.001,0.0342
    +1,0.0,0.0119
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from qg_common.csv_rows import data_rows, write_rows
from qg_common.text_file import read_text

from .errors import LearnedCorrectionError

__all__ = ['LearnedCorrection', 'LearnedCorrectionError', 'CORRECTION_CSV_HEADER',
           'load_learned_correction', 'save_learned_correction']

CORRECTION_CSV_HEADER = 'direction,tau_s,current_a'

# tau is t - t_rev on the sample grid up to rounding; a reversal between samples (a circle)
# gives the first sample after it n = 0 as well.
_GRID_SLACK = 1e-6


def _samples(name: str, values: Sequence[float]) -> Tuple[float, ...]:
    out = tuple(float(v) for v in values)
    for n, v in enumerate(out):
        if not math.isfinite(v):
            raise LearnedCorrectionError(f'{name}: sample {n} is not finite ({v!r})')
    return out


@dataclass(frozen=True)
class LearnedCorrection:
    """Per direction (+1 after the reversal: ``to_positive``) the currents [A] at tau = n Ts,
    in the paper's sign (module docstring); ``sample_period_s`` [s] the controller's Ts.
    Empty for a direction: no correction there. Raises LearnedCorrectionError."""

    sample_period_s: float
    to_positive: Tuple[float, ...] = ()
    to_negative: Tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not (isinstance(self.sample_period_s, (int, float)) and
                math.isfinite(self.sample_period_s) and self.sample_period_s > 0.0):
            raise LearnedCorrectionError(f'sample_period_s must be finite and > 0, got '
                                         f'{self.sample_period_s!r}')
        object.__setattr__(self, 'to_positive', _samples('to_positive', self.to_positive))
        object.__setattr__(self, 'to_negative', _samples('to_negative', self.to_negative))

    @classmethod
    def from_arrays(cls, sample_period_s: float,
                    waveforms: Dict[int, np.ndarray]) -> 'LearnedCorrection':
        """From {direction: currents [A]} (a missing direction: none)."""
        return cls(sample_period_s, tuple(waveforms.get(1, ())), tuple(waveforms.get(-1, ())))

    def waveform(self, direction: int) -> np.ndarray:
        """The currents of one direction [A], paper's sign (a copy)."""
        return np.array(self.to_positive if direction > 0 else self.to_negative, dtype=float)

    def current_a(self, time_since_reversal_s: float, direction: int) -> float:
        """The current to add [A] at tau [s] after a reversal of ``direction`` (+1 / -1)."""
        samples = self.to_positive if direction > 0 else self.to_negative
        x = time_since_reversal_s / self.sample_period_s
        n = int(math.floor(x + _GRID_SLACK))
        if not 0 <= n < len(samples):
            return 0.0
        # Between samples (a reversal between two of the controller's, on a circle): linear
        # in tau, so that the current keeps its time after the reversal; 0 after the last.
        frac = x - n if x - n > _GRID_SLACK else 0.0      # on the grid: the sample itself
        value = samples[n] + frac * ((samples[n + 1] if n + 1 < len(samples) else 0.0)
                                     - samples[n])
        return -value if direction > 0 else value

    def peak_a(self) -> float:
        """max |w| over both directions [A] (0 for none)."""
        return max((abs(v) for v in self.to_positive + self.to_negative), default=0.0)

    def check(self, current_limit_a: float, sample_period_s: float) -> Optional[str]:
        """None when a controller of this limit [A] and period [s] can apply it, else why."""
        if not math.isclose(self.sample_period_s, sample_period_s, rel_tol=1e-9):
            return (f'learned at Ts = {self.sample_period_s:g} s, the controller runs at '
                    f'{sample_period_s:g} s')
        if self.peak_a() > current_limit_a:
            return (f'|current| = {self.peak_a():.6g} A exceeds the current limit '
                    f'{current_limit_a:.6g} A')
        return None


PathLike = Union[str, Path]


def load_learned_correction(path: PathLike) -> LearnedCorrection:
    """Read a correction file (module docstring); LearnedCorrectionError naming file and line."""
    path = Path(path)
    text = read_text(path, 'learned correction', LearnedCorrectionError)
    samples: Dict[int, List[Tuple[float, float]]] = {1: [], -1: []}
    for number, cells, line in data_rows(path, text, CORRECTION_CSV_HEADER, LearnedCorrectionError):
        try:
            direction = int(cells[0])
            tau_s, current_a = float(cells[1]), float(cells[2])
        except ValueError:
            raise LearnedCorrectionError(f'{path}: line {number}: not a number: "{line}"') from None
        if direction not in (1, -1):
            raise LearnedCorrectionError(f'{path}: line {number}: direction must be +1 or -1, '
                                         f'got {cells[0]}')
        if not (math.isfinite(tau_s) and math.isfinite(current_a)):
            raise LearnedCorrectionError(f'{path}: line {number}: not finite: "{line}"')
        samples[direction].append((tau_s, current_a))
    taus = [tau for rows in samples.values() for tau, _ in rows]
    if not taus:
        raise LearnedCorrectionError(f'{path}: no sample')
    steps = [b - a for rows in samples.values() for (a, _), (b, _) in zip(rows, rows[1:])]
    period = steps[0] if steps else 0.0
    for direction, rows in samples.items():
        for n, (tau_s, _) in enumerate(rows):
            if not math.isclose(tau_s, n * period, rel_tol=1e-6, abs_tol=1e-12):
                raise LearnedCorrectionError(
                    f'{path}: direction {direction:+d}: sample {n} at tau {tau_s:g} s, expected '
                    f'{n * period:g} s (samples from tau 0 on one grid, in order)')
    if period <= 0.0:
        raise LearnedCorrectionError(f'{path}: at least two samples of one direction are needed '
                                     'to know the sample period')
    try:
        return LearnedCorrection(period, tuple(c for _, c in samples[1]),
                                 tuple(c for _, c in samples[-1]))
    except LearnedCorrectionError as exc:
        raise LearnedCorrectionError(f'{path}: {exc}') from None


def save_learned_correction(path: PathLike, correction: LearnedCorrection,
                            comments: Sequence[str] = ()) -> Path:
    """Write a correction file (CSV, full float precision); comments become ``#`` lines."""
    ts = correction.sample_period_s
    return write_rows(path, CORRECTION_CSV_HEADER, (
        f'{direction:+d},{n * ts!r},{v!r}' for direction in (-1, 1)
        for n, v in enumerate(correction.waveform(direction).tolist())), comments)
