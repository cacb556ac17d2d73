"""The recording of one axis, from any source, and its samples put on a regular grid (no rclpy).

``AxisRecording`` is the one data type of the project's recordings: the in-process simulation
(``qg_stack.closed_loop.simulate``), the bag readers (qg's /tracking_error, any rosbag2 topic,
the encoder and current of an identification run) and the CSV reader of a drive's trace all
produce it, and the tuner, the identification, the evaluation and the figures take it. Per
sample: the time t [s], the position reference r [m], the tracking error e = r - x [m], the
measured position x [m], the commanded current and its parts [A], and the controller's
bookkeeping (step k, time since reversal, reversal direction, mode). Every signal but t is
optional: a reader fills in what its recording has, and a consumer says in one line what it
lacks (``require``). A simulation also knows what no sensor sees: the true position, the
friction averaged over each period and at every substep.

``on_grid`` puts the samples on the grid t0 + k Ts: the sample period Ts from the times
(median spacing, then a least-squares fit of t against k), repeated samples dropped, gaps of
a few samples filled (r by a cubic through its neighbours, so a reversal inside a gap is still
found at its sample; e linearly), longer gaps left as invalid samples. Every problem is a
one-line ``TraceError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import List, Optional, Tuple

import numpy as np

from .errors import TraceError

__all__ = ['TraceError', 'AxisRecording', 'GridTrace', 'on_grid', 'MIN_SAMPLES',
           'describe_period', 'is_close_period', 'values_at_steps', 'join_by_step']

MIN_SAMPLES = 20              # fewer samples than this is no recording of a reversal
_JITTER_FRACTION = 0.25       # a sample more than this fraction of Ts off the grid is irregular
_SNAP_FRACTION = 1e-4         # a period this close to the expected one is the expected one
_MAX_GRID_PER_SAMPLE = 100    # a grid this many times longer than the samples: a time far off

_FLOAT_SIGNALS = ('reference_m', 'error_m', 'position_m', 'current_feedforward_a',
                  'current_feedback_a', 'current_friction_compensation_a',
                  'current_step_injection_a', 'current_total_a', 'time_since_reversal_s',
                  'position_true_m', 'friction_nm', 'friction_a')
_MATRIX_SIGNALS = ('friction_substeps_a',)
_TYPED_SIGNALS = (('step', np.int64), ('reversal_direction', np.int8), ('current_limited', bool))


def _frozen(array: Optional[np.ndarray], dtype=None) -> Optional[np.ndarray]:
    if array is None:
        return None
    array = np.ascontiguousarray(np.asarray(array, dtype=dtype))
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class AxisRecording:
    """One axis's samples in recording order (read-only arrays). Sign convention: e = r - x.

    t_s [s] counts from time_origin_s (the first sample's absolute time, e.g. a wall-clock
    stamp of 1.7e9 s), so any time offset is harmless; time_source says where t came from
    ('header stamp', 'bag receive time', 'csv column "time [ms]"', 'simulated time').
    Signals a recording does not have are None (the bookkeeping too when a writer left it all
    zero). Currents [A]: current_total_a is the commanded current after the limit, held over
    the period after its sample; current_limited says where the limit clipped it.
    Simulation only: position_true_m (the plant's position, not quantized), friction_nm (the
    plant's friction averaged over the period after the sample) and friction_a (the same in
    current, T_rf / K_T), friction_substeps_a (shape (n, N), T_rf / K_T at each of the N
    substeps of the period after each sample; NaN rows where it was not recorded).
    notes: lines about how the recording was read (the tuner prints them).
    """

    t_s: np.ndarray
    reference_m: Optional[np.ndarray] = None
    error_m: Optional[np.ndarray] = None
    position_m: Optional[np.ndarray] = None
    time_origin_s: float = 0.0
    time_source: str = ''
    step: Optional[np.ndarray] = None
    time_since_reversal_s: Optional[np.ndarray] = None
    reversal_direction: Optional[np.ndarray] = None
    modes: Optional[Tuple[str, ...]] = None
    current_feedforward_a: Optional[np.ndarray] = None
    current_feedback_a: Optional[np.ndarray] = None
    current_friction_compensation_a: Optional[np.ndarray] = None
    current_step_injection_a: Optional[np.ndarray] = None
    current_total_a: Optional[np.ndarray] = None
    current_limited: Optional[np.ndarray] = None
    position_true_m: Optional[np.ndarray] = None
    friction_nm: Optional[np.ndarray] = None
    friction_a: Optional[np.ndarray] = None
    friction_substeps_a: Optional[np.ndarray] = None
    source: str = ''
    topic: str = ''
    notes: Tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = np.asarray(self.t_s).shape[0]
        for name in _FLOAT_SIGNALS + tuple(name for name, _ in _TYPED_SIGNALS):
            value = getattr(self, name)
            if value is not None and np.asarray(value).shape != (n,):
                raise TraceError(f'{self.source or "recording"}: {name} has shape '
                                 f'{np.asarray(value).shape}, t has {n} samples')
        substeps = self.friction_substeps_a
        if substeps is not None and np.asarray(substeps).shape[:1] != (n,):
            raise TraceError(f'{self.source or "recording"}: friction_substeps_a has shape '
                             f'{np.asarray(substeps).shape}, t has {n} samples')
        if self.modes is not None and len(self.modes) != n:
            raise TraceError(f'{self.source or "recording"}: {len(self.modes)} modes for {n} '
                             'samples')
        for name in ('t_s',) + _FLOAT_SIGNALS + _MATRIX_SIGNALS:
            object.__setattr__(self, name, _frozen(getattr(self, name), float))
        for name, dtype in _TYPED_SIGNALS:
            object.__setattr__(self, name, _frozen(getattr(self, name), dtype))

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def has_bookkeeping(self) -> bool:
        return self.time_since_reversal_s is not None and self.reversal_direction is not None

    @property
    def mode(self) -> str:
        """The controller mode of every sample ('' when not recorded, 'mixed' when it changed)."""
        if not self.modes:
            return ''
        return self.modes[0] if len(set(self.modes)) == 1 else 'mixed'

    @property
    def missing_steps(self) -> int:
        """Steps between the first and the last sample that are not in the recording."""
        if self.step is None or len(self) == 0:
            return 0
        return int(self.step.max() - self.step.min() + 1 - np.unique(self.step).size)

    @property
    def error_true_m(self) -> np.ndarray:
        """r - x with the plant's true position (simulation only)."""
        self.require('reference_m', 'position_true_m', purpose='the true error')
        return self.reference_m - self.position_true_m

    @property
    def disturbance_a(self) -> np.ndarray:
        """The equivalent input disturbance of Fig. 6(e): friction minus its compensation [A]
        (simulation only)."""
        self.require('friction_a', 'current_friction_compensation_a',
                     purpose='the equivalent input disturbance')
        return self.friction_a - self.current_friction_compensation_a

    def require(self, *names: str, purpose: str = '') -> None:
        """TraceError (one line) naming the signals among ``names`` this recording lacks."""
        missing = [name for name in names if getattr(self, name) is None]
        if missing:
            raise TraceError(f'{self.source or "the recording"}: no {", ".join(missing)}'
                             + (f' ({purpose} needs it)' if purpose else ''))

    def select(self, mask: np.ndarray) -> 'AxisRecording':
        """The samples where ``mask`` (bool array or indices) selects them."""
        changes = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                changes[f.name] = value[mask]
        if self.modes is not None:
            changes['modes'] = tuple(np.asarray(self.modes, dtype=object)[mask])
        return replace(self, **changes)

    def with_notes(self, *lines: str) -> 'AxisRecording':
        return replace(self, notes=self.notes + tuple(lines))


def values_at_steps(wanted: np.ndarray, have: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (one row per step of ``have``) at the steps ``wanted`` [float]: NaN rows where
    ``have`` lacks a step; a step that ``have`` repeats keeps its last value (a message sent
    again replaces the one before)."""
    have = np.asarray(have, dtype=np.int64)
    values = np.asarray(values, dtype=float)
    wanted = np.asarray(wanted, dtype=np.int64)
    out = np.full((wanted.size,) + values.shape[1:], np.nan)
    if have.size == 0:
        return out
    # np.unique on the reversed steps: the first of each there is the last here.
    last = have.size - 1 - np.unique(have[::-1], return_index=True)[1]
    keys, rows = have[last], values[last]
    pos = np.clip(np.searchsorted(keys, wanted), 0, keys.size - 1)
    hit = keys[pos] == wanted
    out[hit] = rows[pos[hit]]
    return out


def join_by_step(*columns: Tuple[np.ndarray, np.ndarray]) -> Tuple[np.ndarray, List[np.ndarray]]:
    """The steps of all ``columns`` ((steps, values) pairs), sorted, each once, and every
    column's values at them (``values_at_steps``: NaN where a column lacks a step)."""
    union = np.unique(np.concatenate([np.asarray(steps, dtype=np.int64) for steps, _ in columns]
                                     or [np.zeros(0, dtype=np.int64)]))
    return union, [values_at_steps(union, steps, values) for steps, values in columns]


@dataclass(frozen=True, eq=False)
class GridTrace:
    """Samples on the grid t = k Ts, k = 0..n-1 (k = 0 at the first sample).

    valid[k] is False where a sample is missing and was not filled (r and e are NaN there).
    source_index[k]: the AxisRecording sample at grid point k (-1: filled or missing).
    """

    sample_period_s: float
    reference_m: np.ndarray
    error_m: np.ndarray
    valid: np.ndarray
    source_index: np.ndarray
    n_repeated: int
    n_filled: int
    filled_at_s: Tuple[float, ...]
    n_long_gaps: int
    missing_in_long_gaps: int
    period_source: str
    notes: Tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return int(self.reference_m.shape[0])

    @property
    def t_s(self) -> np.ndarray:
        return np.arange(len(self)) * self.sample_period_s


def _fit_period(t: np.ndarray, guess: float) -> Tuple[float, np.ndarray]:
    """(Ts, k) with k = round((t - t0) / Ts) and Ts refined by least squares of t on k."""
    period = guess
    for _ in range(3):
        k = np.rint((t - t[0]) / period).astype(np.int64)
        if k[-1] <= 0:
            break
        kf = k.astype(float)
        kc = kf - kf.mean()
        period = float(np.dot(kc, t - t.mean()) / np.dot(kc, kc))
    k = np.rint((t - t[0]) / period).astype(np.int64)
    return period, k


def _cubic_fill(values: np.ndarray, known: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Values at indices ``at`` from a cubic (Lagrange) through the two known samples on each
    side; linear when a side has fewer."""
    out = np.empty(at.size)
    known_idx = np.flatnonzero(known)
    for j, k in enumerate(at):
        pos = np.searchsorted(known_idx, k)
        left = known_idx[max(0, pos - 2):pos]
        right = known_idx[pos:pos + 2]
        nodes = np.concatenate([left, right])
        if left.size < 2 or right.size < 2:
            nodes = np.concatenate([left[-1:], right[:1]])
        x = nodes.astype(float)
        y = values[nodes]
        total = 0.0
        for i in range(x.size):
            others = np.delete(x, i)
            total += y[i] * float(np.prod((k - others) / (x[i] - others)))
        out[j] = total
    return out


def on_grid(trace: AxisRecording, *, expected_period_s: Optional[float] = None,
            sample_period_s: Optional[float] = None, max_gap_samples: int = 3,
            consecutive: bool = False) -> GridTrace:
    """Put the trace on a regular grid (see the module docstring).

    expected_period_s: the scenario's Ts; a period within 1e-4 of it is taken as exactly it
    (stamps with jitter). sample_period_s: the period given by the user (then the times only
    order the samples). consecutive: the times are receive times (jitter, bursts): the samples
    are taken as consecutive, the period as their mean spacing. Raises TraceError.
    """
    where = trace.source or 'trace'
    n_in = len(trace)
    if n_in < MIN_SAMPLES:
        raise TraceError(f'{where}: too few samples ({n_in}; at least {MIN_SAMPLES} needed)')
    t = np.asarray(trace.t_s, dtype=float)
    r = np.asarray(trace.reference_m, dtype=float)
    e = np.asarray(trace.error_m, dtype=float)
    for name, values in (('time', t), ('reference', r), ('error', e)):
        bad = ~np.isfinite(values)
        if bad.any():
            first = int(np.argmax(bad))
            raise TraceError(f'{where}: {int(bad.sum())} {name} sample(s) are NaN or infinite '
                             f'(first: sample {first})')
    order = np.argsort(t, kind='stable')
    t, r, e = t[order], r[order], e[order]
    notes: List[str] = []

    if sample_period_s is not None or consecutive:
        # Consecutive samples: k = 0, 1, 2, ... (identical times are repeats only with a given
        # period when the times are real stamps; receive times may come in bursts).
        k = np.arange(t.size, dtype=np.int64)
        if sample_period_s is not None:
            period = float(sample_period_s)
            source = 'given (--sample-period-s)'
        else:
            span = float(t[-1] - t[0])
            if not span > 0.0:
                raise TraceError(f'{where}: every sample has the same time: no sample period '
                                 '(give --sample-period-s)')
            period = span / (t.size - 1)
            source = f'mean spacing of the {trace.time_source or "times"}'
    else:
        spacing = np.diff(t)
        positive = spacing[spacing > 0.0]
        if positive.size < MIN_SAMPLES // 2:
            raise TraceError(f'{where}: the times of the samples do not advance (give '
                             '--sample-period-s)')
        guess = float(np.median(positive))
        span_periods = float(t[-1] - t[0]) / guess
        if not span_periods <= _MAX_GRID_PER_SAMPLE * t.size:
            raise TraceError(
                f'{where}: the times span {float(t[-1] - t[0]):.6g} s, {span_periods:.3g} periods '
                f'of {guess * 1e3:.6g} ms for {t.size} samples: some times are far off the '
                'others (give --sample-period-s to take the samples as consecutive)')
        period, k = _fit_period(t, guess)
        source = f'{trace.time_source or "times"}'
        off = np.abs((t - t[0]) / period - k)
        irregular = off > _JITTER_FRACTION
        if irregular.mean() > 0.01:
            raise TraceError(
                f'{where}: the samples are not on a regular grid ({int(irregular.sum())} of '
                f'{t.size} more than {_JITTER_FRACTION:g} Ts off the period {period * 1e3:.6g} ms '
                f'of the {source}): give --sample-period-s to take them as consecutive')
    if expected_period_s is not None and abs(period / expected_period_s - 1.0) < _SNAP_FRACTION:
        period = float(expected_period_s)
    elif not consecutive and sample_period_s is None:
        period = float(round(period * 1e9) / 1e9) if period > 1e-6 else period

    # Repeated grid points: keep the first sample of each.
    keep = np.concatenate(([True], np.diff(k) > 0))
    n_repeated = int((~keep).sum())
    if n_repeated:
        notes.append(f'{n_repeated} repeated sample(s) (same time as the one before) dropped')
    k, r, e, idx = k[keep], r[keep], e[keep], order[keep]
    k = k - k[0]
    n = int(k[-1]) + 1
    grid_r = np.full(n, np.nan)
    grid_e = np.full(n, np.nan)
    source_index = np.full(n, -1, dtype=np.int64)
    grid_r[k], grid_e[k], source_index[k] = r, e, idx
    valid = np.zeros(n, dtype=bool)
    valid[k] = True

    # Gaps: fill the short ones, leave the long ones invalid.
    jumps = np.diff(k) - 1
    fill_at: List[np.ndarray] = []
    n_long, missing_long = 0, 0
    for i in np.flatnonzero(jumps > 0):
        missing = int(jumps[i])
        if missing <= max_gap_samples:
            fill_at.append(np.arange(k[i] + 1, k[i + 1]))
        else:
            n_long += 1
            missing_long += missing
    filled_at: Tuple[float, ...] = ()
    n_filled = 0
    if fill_at:
        at = np.concatenate(fill_at)
        grid_r[at] = _cubic_fill(grid_r, valid, at)
        known = np.flatnonzero(valid)
        grid_e[at] = np.interp(at, known, grid_e[known])
        valid[at] = True
        n_filled = int(at.size)
        filled_at = tuple(float(a) * period for a in at)
    for array in (grid_r, grid_e, valid, source_index):
        array.setflags(write=False)
    return GridTrace(sample_period_s=period, reference_m=grid_r, error_m=grid_e, valid=valid,
                     source_index=source_index, n_repeated=n_repeated, n_filled=n_filled,
                     filled_at_s=filled_at, n_long_gaps=n_long, missing_in_long_gaps=missing_long,
                     period_source=source, notes=tuple(notes))


def describe_period(period_s: float) -> str:
    """'1 ms (1 kHz)' style."""
    hz = 1.0 / period_s
    rate = f'{hz / 1e3:.6g} kHz' if hz >= 1e3 else f'{hz:.6g} Hz'
    return f'{period_s * 1e3:.6g} ms ({rate})'


def is_close_period(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=_SNAP_FRACTION)
