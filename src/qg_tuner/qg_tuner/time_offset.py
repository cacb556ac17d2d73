"""Tuning a friction-compensation time offset from recorded runs (instead of, or before, a step).

The conventional compensation reads the table once per sample and the ZOH holds it for the
period, about a delay of Ts / 2 (Section III-B, Fig. 6(e)-(f)). Reading the table at the
reference of t_k + delta (``friction_table_time_offset_s``) shifts that bias; to first order
the compensation-induced error after the reversal scales with (delta* - delta), so a signed
measure of the inverse lobe is close to linear in delta near its zero. The procedure, as a
user would run it on a machine:

1. the conventional run (delta = 0) gives e_c, its glitch and its inverse lobe [tau_i, ...];
2. a run at delta = Ts / 2 (the ZOH's half period);
3. the secant through the two signed measures gives the next trial (clipped to [0, Ts]); one
   more run there; at most ``max_runs`` runs;
4. the offset chosen is the trial with the smallest inverse response whose glitch is not
   larger than the conventional one (by ``glitch_tolerance``), else delta = 0.

The signed measure is the mean of the mirrored error e_m = -d e over the conventional run's
inverse lobe (tau_i to twice the lobe's peak time past tau_i), averaged over the reversals:
positive while an inverse response remains, negative once the offset over-compensates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, List, Optional, Sequence

import numpy as np

from qg_recording.axis_recording import AxisRecording

from .errors import TuningError
from .evaluation import ReversalMetrics, reversal_metrics
from .tuning import split_reversals

__all__ = ['OffsetTrial', 'OffsetTuning', 'LobeWindow', 'lobe_window', 'signed_lobe_measure',
           'next_trial_offset', 'choose_offset', 'OffsetSearch', 'tune_time_offset',
           'FIRST_TRIAL_FRACTION']

FIRST_TRIAL_FRACTION = 0.5     # the first trial offset after the conventional run, in Ts (the ZOH's half)

# A run's per-sample arrays as on /tracking_error: 't', 'e', 'tau', 'direction'.


@dataclass(frozen=True)
class LobeWindow:
    """The conventional run's inverse lobe, in samples after the reversal: [start, stop)."""

    start: int
    stop: int


@dataclass(frozen=True)
class OffsetTrial:
    offset_s: float
    measure_m: float                  # signed mean of e_m over the lobe window [m]
    glitch_m: float                   # largest glitch over the reversals [m]
    inverse_m: float                  # largest inverse-response peak [m]
    metrics: Sequence[ReversalMetrics] = ()


@dataclass(frozen=True)
class OffsetTuning:
    offset_s: float                   # the chosen friction_table_time_offset_s [s]
    trials: Sequence[OffsetTrial]     # every recorded run, in the order run
    conventional: OffsetTrial         # the run at offset 0

    def describe(self) -> str:
        chosen = next(t for t in self.trials if t.offset_s == self.offset_s)
        return (f'friction_table_time_offset_s = {self.offset_s * 1e3:.4g} ms after '
                f'{len(self.trials)} runs: inverse {self.conventional.inverse_m * 1e6:.4f} -> '
                f'{chosen.inverse_m * 1e6:.4f} um, glitch {self.conventional.glitch_m * 1e6:.4f} '
                f'-> {chosen.glitch_m * 1e6:.4f} um')


def _metrics(trace: AxisRecording, sample_period_s: float) -> List[ReversalMetrics]:
    return reversal_metrics(trace, sample_period_s)


def lobe_window(conventional: AxisRecording, sample_period_s: float) -> LobeWindow:
    """The inverse lobe of the conventional run (the reversal with the largest one)."""
    metrics = _metrics(conventional, sample_period_s)
    lobes = [m for m in metrics if m.inverse_peak_m > 0.0]
    if not lobes:
        raise TuningError('the conventional run shows no inverse response: no time offset to tune')
    worst = max(lobes, key=lambda m: m.inverse_peak_m)
    peak = int(round(worst.inverse_after_s / sample_period_s))
    glitch = int(round(worst.glitch_after_s / sample_period_s))
    return LobeWindow(start=glitch + 1, stop=peak + (peak - glitch))


def signed_lobe_measure(trace: AxisRecording, window: LobeWindow, sample_period_s: float) -> float:
    """Mean of e_m = -d e over the window, averaged over the complete reversal windows [m]."""
    windows = split_reversals(trace.time_since_reversal_s, trace.reversal_direction, sample_period_s,
                              t=trace.t_s)
    error = np.asarray(trace.error_m, dtype=float)
    values = [float(np.mean(-d * error[s + window.start:s + window.stop]))
              for s, d in zip(windows.starts, windows.directions)]
    if not values:
        raise TuningError('no complete reversal window in the run')
    return float(np.mean(values))


def next_trial_offset(trials: Sequence[OffsetTrial], sample_period_s: float) -> float:
    """The secant step through the last two trials, clipped to [0, Ts] [s]."""
    a, b = trials[-2], trials[-1]
    slope = (b.measure_m - a.measure_m) / (b.offset_s - a.offset_s)
    if slope == 0.0 or not np.isfinite(slope):
        return b.offset_s
    return float(np.clip(b.offset_s - b.measure_m / slope, 0.0, sample_period_s))


def choose_offset(trials: Sequence[OffsetTrial], glitch_tolerance: float = 0.0) -> float:
    """The trial with the smallest inverse response and a glitch not larger than at offset 0."""
    base = next(t for t in trials if t.offset_s == 0.0)
    allowed = [t for t in trials if t.glitch_m <= base.glitch_m * (1.0 + glitch_tolerance) + 1e-12]
    return min(allowed, key=lambda t: (t.inverse_m, t.offset_s)).offset_s


class OffsetSearch:
    """The procedure of the module docstring one run at a time: ``next_offset()`` is the
    offset to record next (None: done), ``add(trace)`` takes that run, ``result()`` the
    tuning. The caller records the runs, so searches of several axes can share them: the
    axes of one circle each search their own offset in the same runs (each axis' error
    depends on its own loop only)."""

    def __init__(self, conventional: AxisRecording, sample_period_s: float, max_runs: int = 3,
                 glitch_tolerance: float = 0.0) -> None:
        if max_runs < 1:
            raise TuningError(f'max_runs must be >= 1, got {max_runs}')
        self.sample_period_s = sample_period_s
        self.max_runs = max_runs
        self.glitch_tolerance = glitch_tolerance
        self.window = lobe_window(conventional, sample_period_s)
        self.trials: List[OffsetTrial] = [self._trial(0.0, conventional)]
        self._offset = FIRST_TRIAL_FRACTION * sample_period_s

    def _trial(self, offset_s: float, trace: AxisRecording) -> OffsetTrial:
        metrics = _metrics(trace, self.sample_period_s)
        return OffsetTrial(offset_s, signed_lobe_measure(trace, self.window, self.sample_period_s),
                           max(m.glitch_m for m in metrics), max(m.inverse_peak_m for m in metrics),
                           tuple(metrics))

    def next_offset(self) -> Optional[float]:
        """The offset of the next run [s]; None once ``max_runs`` ran or it was run already."""
        if len(self.trials) > self.max_runs or any(abs(t.offset_s - self._offset) < 1e-9
                                                   for t in self.trials):
            return None
        return self._offset

    def add(self, trace: AxisRecording) -> None:
        """The run recorded at ``next_offset()``."""
        offset = self.next_offset()
        if offset is None:
            raise TuningError('the time-offset search is done: no run to add')
        self.trials.append(self._trial(offset, trace))
        self._offset = next_trial_offset(self.trials, self.sample_period_s)

    def result(self) -> OffsetTuning:
        return OffsetTuning(choose_offset(self.trials, self.glitch_tolerance), tuple(self.trials),
                            self.trials[0])


def tune_time_offset(run: Callable[[float], AxisRecording], sample_period_s: float,
                     conventional: Optional[AxisRecording] = None, max_runs: int = 3,
                     glitch_tolerance: float = 0.0) -> OffsetTuning:
    """The procedure of the module docstring. ``run(offset_s)`` records one run of the
    conventional compensation with that offset and returns its trace; ``conventional`` is the
    run at offset 0 when it was recorded already (it does not count in ``max_runs``)."""
    if max_runs < 1:
        raise TuningError(f'max_runs must be >= 1, got {max_runs}')
    search = OffsetSearch(run(0.0) if conventional is None else conventional, sample_period_s,
                          max_runs, glitch_tolerance)
    while True:
        offset = search.next_offset()
        if offset is None:
            return search.result()
        search.add(run(offset))
