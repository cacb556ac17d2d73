"""Tuning from a whole trace by the controller's bookkeeping (no rclpy): the trace cut into
reversal windows by its tau and direction (``split_reversals``), each direction's windows
averaged and tuned by Fig. 8 (``tune_trace``). A recording of any axis is tuned from its
reference by ``qg_tuner.tune_recording``; the evaluation, the re-tuning, the time offset and
the learning use ``split_reversals``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np

from qg_common.scenario import NominalModel
from qg_controller.design import PidDesign

from .errors import TuningError
from .tuning import TuningResult, _check_options, _tune_window, _unit_step


@dataclass(frozen=True, eq=False)
class TraceWindows:
    """The complete reversal windows of a trace: first sample index and direction of each,
    n_samples per window (all cut to it), and what was left out and why (counts)."""

    starts: np.ndarray
    directions: np.ndarray
    n_samples: int
    n_start_of_motion: int
    n_incomplete: int
    n_no_direction: int


def split_reversals(tau: np.ndarray, direction: np.ndarray, sample_period_s: float, *,
                    t: Optional[np.ndarray] = None, is_start: Optional[np.ndarray] = None,
                    window_s: Optional[float] = None) -> TraceWindows:
    """Cut a trace into reversal windows, as the controller publishes it on /tracking_error.

    tau [s] (time since the last reversal) and direction (+1 / -1, 0: none yet) per sample. A
    window starts at the first sample and wherever tau falls back or the direction changes,
    and ends before the next start. Left out:

    * the start of motion (not a reversal of the paper): the window whose first sample has
      is_start true, when is_start (bool per sample) is given; otherwise the window beginning
      at the first sample of the trace when its direction is +1, its tau is ~0 and (if t [s]
      per sample is given) t is ~0 there;
    * windows with direction 0;
    * incomplete windows: not starting at tau ~0 (the recording began after the reversal), with
      a missing sample (tau off the grid k Ts), or shorter than needed. Needed is
      round(window_s / Ts) when window_s [s] is given, else the shortest window that another
      reversal closes (so only the last, open window can be dropped for length); with no
      closed window at all, the single window is used whole.
    """
    tau = np.asarray(tau, dtype=float).reshape(-1)
    direction = np.asarray(direction).reshape(-1)
    n_total = tau.size
    if direction.size != n_total:
        raise TuningError(f'tau has {n_total} samples, direction {direction.size}')
    if n_total == 0:
        raise TuningError('empty trace')
    if not np.all(np.isfinite(tau)):
        raise TuningError('tau must be finite')
    half = 0.5 * sample_period_s

    starts = np.concatenate(([0], np.flatnonzero((np.diff(tau) < -half)
                                                  | (np.diff(direction) != 0)) + 1))
    ends = np.append(starts[1:], n_total)
    lengths = ends - starts
    closed = np.arange(starts.size) < starts.size - 1
    dirs = direction[starts].astype(int)

    # Missing samples: inside a window, tau must be (k - start) Ts.
    window_of = np.repeat(np.arange(starts.size), lengths)
    offset = np.arange(n_total) - starts[window_of]
    off_grid = np.abs(tau - tau[starts][window_of] - offset * sample_period_s) > half
    gap = np.add.reduceat(off_grid.astype(np.int64), starts) > 0
    late = tau[starts] > half

    if is_start is not None:
        flags = np.asarray(is_start, dtype=bool).reshape(-1)
        if flags.size != n_total:
            raise TuningError(f'tau has {n_total} samples, is_start {flags.size}')
        start_of_motion = flags[starts]
    else:
        at_zero = t is None or abs(float(np.asarray(t, dtype=float).reshape(-1)[0])) < half
        start_of_motion = np.zeros(starts.size, dtype=bool)
        start_of_motion[0] = bool(dirs[0] == 1 and not late[0] and at_zero)

    no_direction = ~np.isin(dirs, (1, -1))
    candidate = ~start_of_motion & ~no_direction & ~gap & ~late
    if window_s is not None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise TuningError(f'window_s must be finite and > 0, got {window_s!r}')
        needed = int(round(window_s / sample_period_s))
    elif np.any(candidate & closed):
        needed = int(lengths[candidate & closed].min())
    elif np.any(candidate):
        needed = int(lengths[candidate].max())
    else:
        needed = 0
    complete = candidate & (lengths >= max(needed, 1))
    return TraceWindows(starts=starts[complete], directions=dirs[complete], n_samples=needed,
                        n_start_of_motion=int(start_of_motion.sum()),
                        n_incomplete=int((~start_of_motion & ~no_direction & ~complete).sum()),
                        n_no_direction=int(no_direction.sum()))


def tune_trace(tau: np.ndarray, e: np.ndarray, direction: np.ndarray, design: PidDesign,
               nominal_model: NominalModel, sample_period_s: float, *,
               t: Optional[np.ndarray] = None, is_start: Optional[np.ndarray] = None,
               window_s: Optional[float] = None, step_model: str = 'continuous',
               relaxation: str = 'cutoff', glitch_tolerance: float = 0.05,
               noise_floor_m: float = 0.0, eq10: str = 'lobe',
               rounding_m: float = 0.0) -> Dict[int, TuningResult]:
    """Tune each reversal direction once from a whole recorded trace of the conventional mode.

    tau [s], e [m] (original sign, e = r - x) and direction (+1 / -1 / 0) per sample, as on
    /tracking_error. The complete windows (split_reversals: t, is_start and window_s go there)
    of each direction are aligned on the Ts grid and averaged into one e_c, then tuned by
    tune_direction (other options as there). Returns {direction: TuningResult} for the
    directions that have a complete window; raises TuningError when none has.

    This is the bookkeeping-based entry (the controller's tau and direction per sample); a
    recording of any axis is tuned from its reference by qg_tuner.tune_recording.
    """
    _check_options(step_model, relaxation, glitch_tolerance, noise_floor_m, eq10, rounding_m)
    e = np.asarray(e, dtype=float).reshape(-1)
    tau = np.asarray(tau, dtype=float).reshape(-1)
    if e.size != tau.size:
        raise TuningError(f'tau has {tau.size} samples, e {e.size}')
    if not np.all(np.isfinite(e)):
        raise TuningError('e must be finite')
    windows = split_reversals(tau, direction, sample_period_s, t=t, is_start=is_start,
                              window_s=window_s)
    if windows.starts.size == 0:
        raise TuningError(f'no complete reversal window in the trace ({windows.n_incomplete} '
                          f'incomplete, {windows.n_start_of_motion} start of motion)')
    n = windows.n_samples
    e_us = _unit_step(design, nominal_model, sample_period_s, n, step_model)
    stacked = e[windows.starts[:, None] + np.arange(n)[None, :]]
    results: Dict[int, TuningResult] = {}
    for d in (-1, 1):
        rows = windows.directions == d
        if not rows.any():
            continue
        try:
            results[d] = _tune_window(stacked[rows].mean(axis=0), d, e_us,
                                      sample_period_s, step_model, relaxation,
                                      glitch_tolerance, noise_floor_m, int(rows.sum()),
                                      eq10, rounding_m)
        except TuningError as exc:
            raise TuningError(f'direction {d:+d}: {exc}') from None
    return results
