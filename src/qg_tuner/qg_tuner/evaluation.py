"""Metrics of a run per reversal: quadrant glitch, inverse response, RMS error (Section V).

Same definitions as the tuner (qg_tuner.tuning), in the mirrored frame
e_m = -d e, so the glitch is negative and the inverse response positive for both directions:

* glitch: -min e_m over the window, and its time after the reversal (tau_q);
* inverse response: max e_m after tau_i, the first sample with e_m >= 0 after the first dip
  (the first sample below half the glitch), and its time after the reversal (0 when the
  error never crosses zero, as without compensation). With one dip, tau_i is the first
  zero crossing after tau_q; where a later dip is deeper than the first (a step too large
  makes one), the glitch is that dip's and the lobe between the two still counts. A lobe
  of the inverse sign that rises after the reversal before the first dip (a friction table
  larger than the stage's friction: T_c -20 %, a pre-rolling shape unlike the table's; a
  learned waveform that pushes too early) counts as well, where it is the larger: the
  paper's "tracking error in the direction opposite to the quadrant glitch", whatever its
  order; the error at the reversal itself (tau = 0), carried from before it, does not;
* RMS of e over the window.

Magnitudes are >= 0 and in metres here; callers convert. The start of motion is not a
reversal and is left out (qg_tuner.tuning.split_reversals). A recording without the
controller's bookkeeping is measured by reversal_metrics_from_reference (reversals found from
the reference, qg_tuner.reversals).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from qg_recording.axis_recording import AxisRecording

from .tuning import split_reversals

__all__ = ['ReversalMetrics', 'reversal_metrics', 'reversal_metrics_from_reference',
           'metrics_table', 'window_metrics', 'DEFAULT_WINDOW_S']

DEFAULT_WINDOW_S = 0.2


@dataclass(frozen=True)
class ReversalMetrics:
    t_s: float                 # time of the reversal of the reference [s]
    direction: int             # velocity sign after it
    glitch_m: float            # quadrant glitch, magnitude >= 0 [m]
    glitch_after_s: float      # tau_q [s]
    inverse_peak_m: float      # inverse-response peak, magnitude >= 0 [m]
    inverse_after_s: float     # time of that peak after the reversal [s] (NaN: none)
    rms_m: float               # RMS error over the window [m]

    def as_json(self) -> dict:
        """The run_stack JSON shape: micrometres, magnitudes."""
        return {
            't_s': round(self.t_s, 9), 'direction': self.direction,
            'glitch_um': self.glitch_m * 1e6, 'glitch_after_s': self.glitch_after_s,
            'inverse_peak_um': self.inverse_peak_m * 1e6,
            'inverse_after_s': None if np.isnan(self.inverse_after_s) else self.inverse_after_s,
            'rms_um': self.rms_m * 1e6,
        }


def window_metrics(e_window: np.ndarray, direction: int, sample_period_s: float):
    """(glitch [m], tau_q [s], inverse-response peak [m], its time [s] or NaN) of the error
    ``e_window`` [m] from a reversal of ``direction`` on, as the module's head defines them."""
    e_m = -direction * e_window
    k_q = int(np.argmin(e_m))
    glitch = max(-float(e_m[k_q]), 0.0)
    # The lobe after the first dip, whatever comes later: where a later dip is the deepest
    # (a step too large), k_q is that one and the lobe before it must still count.
    k_first = int(np.flatnonzero(e_m <= 0.5 * e_m[k_q])[0]) if glitch > 0.0 else k_q
    crossing = np.flatnonzero(e_m[k_first + 1:] >= 0.0)
    k_p = None
    if crossing.size:
        k_i = k_first + 1 + int(crossing[0])
        k_p = k_i + int(np.argmax(e_m[k_i:]))
    # A lobe of the inverse sign that rises after the reversal, before the first dip (a table
    # that over-compensates, a learned waveform that pushes too early), counts too; the error
    # at the reversal itself (k = 0), carried from before it, does not.
    if k_first > 0:
        k_pre = int(np.argmax(e_m[:k_first]))
        if k_pre > 0 and e_m[k_pre] > 0.0 and (k_p is None or e_m[k_pre] > e_m[k_p]):
            k_p = k_pre
    if k_p is None:
        return glitch, k_q * sample_period_s, 0.0, float('nan')
    return glitch, k_q * sample_period_s, max(float(e_m[k_p]), 0.0), k_p * sample_period_s


def reversal_metrics(recording: AxisRecording, sample_period_s: float,
                     window_s: Optional[float] = DEFAULT_WINDOW_S) -> List[ReversalMetrics]:
    """One ReversalMetrics per complete reversal window of a recording with the controller's
    bookkeeping (t, e, tau since the reversal, direction +1 / -1, as on /tracking_error), in
    time order. window_s: the part of each window measured (None: up to the next reversal).
    """
    recording.require('error_m', 'time_since_reversal_s', 'reversal_direction',
                      purpose='the metrics per reversal')
    t_s = np.asarray(recording.t_s, dtype=float)
    error_m = np.asarray(recording.error_m, dtype=float)
    windows = split_reversals(recording.time_since_reversal_s, recording.reversal_direction,
                              sample_period_s, t=t_s, window_s=window_s)
    n = windows.n_samples
    metrics = []
    for start, direction in zip(windows.starts, windows.directions):
        e_window = error_m[start:start + n]
        glitch, tau_q, inverse, tau_p = window_metrics(e_window, int(direction), sample_period_s)
        metrics.append(ReversalMetrics(
            t_s=float(t_s[start] - recording.time_since_reversal_s[start]),
            direction=int(direction),
            glitch_m=glitch, glitch_after_s=tau_q, inverse_peak_m=inverse, inverse_after_s=tau_p,
            rms_m=float(np.sqrt(np.mean(e_window ** 2)))))
    return metrics


def metrics_table(cases: dict) -> str:
    """A text table: one row per case and reversal (cases: name -> list of ReversalMetrics)."""
    lines = [f'{"case":<14}{"reversal":>10}{"dir":>5}{"glitch":>10}{"at":>7}'
             f'{"inverse":>10}{"at":>7}{"RMS":>9}',
             f'{"":<14}{"[s]":>10}{"":>5}{"[um]":>10}{"[ms]":>7}{"[um]":>10}{"[ms]":>7}{"[um]":>9}']
    for name, rows in cases.items():
        for m in rows:
            inverse_at = '-' if np.isnan(m.inverse_after_s) else f'{m.inverse_after_s * 1e3:.0f}'
            lines.append(f'{name:<14}{m.t_s:>10.3f}{m.direction:>+5d}{m.glitch_m * 1e6:>10.4f}'
                         f'{m.glitch_after_s * 1e3:>7.0f}{m.inverse_peak_m * 1e6:>10.4f}'
                         f'{inverse_at:>7}{m.rms_m * 1e6:>9.4f}')
    return '\n'.join(lines)



def reversal_metrics_from_reference(t_s: np.ndarray, reference_m: np.ndarray,
                                    error_m: np.ndarray, sample_period_s: float,
                                    window_s: Optional[float] = DEFAULT_WINDOW_S,
                                    resolution_m: float = 0.0) -> List[ReversalMetrics]:
    """reversal_metrics for a recording without the controller's bookkeeping: the reversals
    from the reference itself (qg_tuner.reversals), samples t = t_s[0] + k Ts consecutive.

    t_s, reference_m, error_m per sample [s, m, m]; window_s as in reversal_metrics (None: up
    to the next reversal). The last window is measured when it is at least window_s long.
    """
    from .reversals import find_reversals
    t_s = np.asarray(t_s, dtype=float)
    error_m = np.asarray(error_m, dtype=float)
    scan = find_reversals(np.asarray(reference_m, dtype=float), resolution_m=resolution_m)
    starts = [rev.index for rev in scan.reversals]
    ends = starts[1:] + [error_m.size]
    lengths = [end - start for start, end in zip(starts, ends)]
    if window_s is not None:
        n = int(round(window_s / sample_period_s))
    elif len(lengths) > 1:
        n = min(lengths[:-1])
    else:
        n = lengths[0] if lengths else 0
    metrics = []
    for rev, length in zip(scan.reversals, lengths):
        if length < n or n < 2:
            continue
        e_window = error_m[rev.index:rev.index + n]
        glitch, tau_q, inverse, tau_p = window_metrics(e_window, rev.direction, sample_period_s)
        metrics.append(ReversalMetrics(
            t_s=float(t_s[rev.index]), direction=rev.direction, glitch_m=glitch,
            glitch_after_s=tau_q, inverse_peak_m=inverse, inverse_after_s=tau_p,
            rms_m=float(np.sqrt(np.mean(e_window ** 2)))))
    return metrics
